"""Give freed memory back to the system while the server runs.

Under many busy tabs the server's threads allocate and free a great deal (plans, meshes, MuJoCo
models, recordings), and glibc's malloc keeps most freed pages in its heaps rather than returning
them, so the resident size climbs for minutes though nothing leaks (docs/benchmarks.md, "Soak").
`malloc_trim(0)` hands the free pages of every arena back; the server calls it every `EVERY_S`
seconds and when a tab closes. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading

EVERY_S = 10.0
"""Seconds between trims while the server runs (a trim takes a few milliseconds)."""


def _libc_trim():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc.malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None


_TRIM = _libc_trim()


def trim() -> bool:
    """Return free heap pages to the system now; whether this C library can."""
    if _TRIM is None:
        return False
    _TRIM(0)
    return True


class PeriodicTrim:
    """A daemon thread that trims every `every_s` seconds until `stop()`."""

    def __init__(self, every_s: float = EVERY_S) -> None:
        self._stop = threading.Event()
        self.every_s = every_s
        self.trims = 0
        self._thread = threading.Thread(target=self._loop, name="memory-trim", daemon=True)
        if _TRIM is not None:
            self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(self.every_s):
            self.trims += trim()

    def stop(self) -> None:
        self._stop.set()
