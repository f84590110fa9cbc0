"""Shared fixtures: every test writes Minari datasets into its own temporary root."""

from __future__ import annotations

import pytest


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    """A fresh, private MINARI_DATASETS_PATH for one test."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root
