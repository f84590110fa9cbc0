"""The one exception type a user sees.

Anything the user can get wrong (a scene name, a layout, an obstacle, a dataset id, a checkpoint)
raises `DogError` with a one-line message naming what was wrong. The CLI prints it without a
traceback; the playground shows it as a notification. It subclasses `ValueError` so library callers
can catch it the usual way.
"""

from __future__ import annotations


class DogError(ValueError):
    """A user-facing error: one clear line, no traceback needed."""
