"""The server hands freed heap memory back to the system (`playground.memory_trim`): without it,
the soak's resident size climbed for minutes on memory malloc kept but nothing used."""

from __future__ import annotations

import time

import psutil
import pytest

from playground.memory_trim import PeriodicTrim, trim


def _rss_mb() -> float:
    return psutil.Process().memory_info().rss / 1e6


@pytest.mark.skipif(not trim(), reason="not glibc: nothing to trim")
def test_a_trim_returns_freed_small_blocks_to_the_system():
    blocks = [bytes(2000) for _ in range(100_000)]  # ~200 MB in blocks malloc keeps in its heap
    keep = blocks[::200]  # a few survivors, so the freed pages sit between live ones
    del blocks
    before = _rss_mb()
    assert trim()
    after = _rss_mb()
    assert before - after > 100, (before, after)
    assert len(keep) == 500


@pytest.mark.skipif(not trim(), reason="not glibc: nothing to trim")
def test_the_periodic_trim_runs_until_stopped():
    t = PeriodicTrim(every_s=0.05)
    time.sleep(0.5)
    t.stop()
    done = t.trims
    assert done >= 3
    time.sleep(0.2)
    assert t.trims <= done + 1
