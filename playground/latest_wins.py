"""A one-slot background worker: a newer job replaces a pending one, so nothing queues up.

viser runs callbacks on its own threads; planning must not block them. Each session owns one
`LatestWins`: slider drags submit a job per change, and only the newest pending job runs once the
current one finishes. Errors go to `on_error` and never kill the thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class LatestWins:
    """Runs submitted jobs one at a time on a daemon thread; a pending job is superseded by a newer one."""

    def __init__(self, name: str, on_error: Callable[[BaseException], None]) -> None:
        self._cv = threading.Condition()
        self._pending: Callable[[], None] | None = None
        self._busy = False
        self._stopped = False
        self._on_error = on_error
        self.ran = 0
        """Jobs run (each to its end or its error)."""
        self.superseded = 0
        """Jobs replaced by a newer one before they ran."""
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None]) -> None:
        with self._cv:
            self.superseded += self._pending is not None
            self._pending = job
            self._cv.notify()

    @property
    def busy(self) -> bool:
        with self._cv:
            return self._busy or self._pending is not None

    @property
    def has_pending(self) -> bool:
        """Whether a newer job waits (a running job can check it and stop early)."""
        with self._cv:
            return self._pending is not None

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no job is running or pending (for tests and scripted use)."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._busy and self._pending is None, timeout=timeout)

    def stop(self, timeout: float = 30.0) -> None:
        """Drop the pending job and wait for the running one to finish: a daemon thread still inside
        torch when the interpreter exits aborts the process ("terminate called ...")."""
        with self._cv:
            self._stopped = True
            self._pending = None
            self._cv.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._pending is not None or self._stopped)
                if self._stopped:
                    return
                job, self._pending, self._busy = self._pending, None, True
            try:
                job()
            except BaseException as e:  # noqa: BLE001 - a user's input must never kill the worker
                self._on_error(e)
            finally:
                with self._cv:
                    self.ran += 1
                    self._busy = False
                    self._cv.notify_all()
