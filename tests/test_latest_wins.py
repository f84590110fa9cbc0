"""The playground's one-slot worker: a newer job replaces a pending one, and it counts both."""

from __future__ import annotations

import threading

from playground.latest_wins import LatestWins


def test_a_newer_job_supersedes_the_pending_one_and_both_are_counted():
    errors: list[BaseException] = []
    worker = LatestWins("test", on_error=errors.append)
    release, started, ran = threading.Event(), threading.Event(), []

    def blocking():
        started.set()
        release.wait(10)
        ran.append("first")

    try:
        worker.submit(blocking)
        assert started.wait(10)
        for k in range(5):  # while the first runs: each replaces the one before it
            worker.submit(lambda k=k: ran.append(k))
        assert worker.has_pending and worker.superseded == 4
        release.set()
        assert worker.wait_idle(10)
        assert ran == ["first", 4]  # only the newest pending job ran
        assert (worker.ran, worker.superseded) == (2, 4)

        worker.submit(lambda: 1 / 0)  # an error is reported, counted as run, and the worker goes on
        assert worker.wait_idle(10) and len(errors) == 1 and worker.ran == 3
        worker.submit(lambda: ran.append("after"))
        assert worker.wait_idle(10) and ran[-1] == "after"
    finally:
        worker.stop()
