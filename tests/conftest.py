"""Shared fixtures: every test writes Minari datasets into its own temporary root.

The suite runs on pytest-xdist workers (`-n auto`, one file per worker): each worker, and each
process it starts, gets one torch/OpenMP thread, so that workers share the cores rather than
oversubscribe them (two multi-threaded torch processes on two cores run several times slower).
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"  # before torch is imported; subprocesses inherit it
    os.environ["MKL_NUM_THREADS"] = "1"

import pytest


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    """A fresh, private MINARI_DATASETS_PATH for one test."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def read_rrd(path):
    """Rows per entity path and which entities are static, read back with rerun's own reader."""
    import collections
    import warnings

    from rerun.chunk import RrdReader

    rows, static, chunks = collections.Counter(), {}, collections.defaultdict(list)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file cut off by a kill has no footer: rerun warns, reads on
        for chunk in RrdReader(str(path)).stream():
            rows[chunk.entity_path] += chunk.num_rows
            static[chunk.entity_path] = chunk.is_static
            chunks[chunk.entity_path].append(chunk)
    return rows, static, chunks


def column_values(chunk_list, suffix):
    """All values of the column whose name ends with `suffix`, over a list of chunks."""
    out = []
    for chunk in chunk_list:
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n.endswith(suffix)]
        assert names, f"no column {suffix} in {batch.schema.names}"
        for cell in batch.column(names[0]).to_pylist():
            out.extend(cell if cell is not None else [])
    return out
