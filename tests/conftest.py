"""Shared fixtures: every test writes Minari datasets into its own temporary root."""

from __future__ import annotations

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
