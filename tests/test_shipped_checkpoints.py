"""Every checkpoint shipped in assets/checkpoints loads, is small, and names the scene and data that
made it; every cell of every reward table has its models shipped (a user's `rewards` runs as is)."""

from __future__ import annotations

import json

import pytest

from dog_core.models.bc import load_bc
from dog_core.models.executor import load_executor
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import ASSETS
from dog_core.worlds.registry import get_world, worlds

SHIPPED = sorted(p for p in (ASSETS / "checkpoints").iterdir() if p.is_dir())


@pytest.mark.parametrize("directory", SHIPPED, ids=lambda p: p.name)
def test_a_shipped_checkpoint_loads_and_is_small(directory):
    for path in directory.iterdir():
        if ".train." not in path.name:  # resumable training state, never committed
            assert path.stat().st_size < 10 * 1024 * 1024, path
    planner = DiffusionPlanner.load(directory)
    world = get_world(planner.meta["scene"])
    assert planner.state_dims == world.scene.state_dims
    assert planner.meta["dataset_id"] and planner.meta["train_steps"] > 0
    load_executor(directory)
    assert _meta(directory, "executor")["scene"] == planner.meta["scene"]
    if (directory / "bc.json").exists():
        load_bc(directory)
        assert _meta(directory, "bc")["dataset_id"] == planner.meta["dataset_id"]


def _meta(directory, stem: str) -> dict:
    return json.loads((directory / f"{stem}.json").read_text())


def test_every_reward_table_cell_has_its_models():
    tables = [(w, w.reward_table) for w in worlds().values() if getattr(w, "reward_table", None) is not None]
    assert {w.scene.name for w, _ in tables} >= {"hopper", "halfcheetah", "walker2d"}
    for world, table in tables:
        for level in table.levels:
            directory = table.checkpoint_dir(level)
            for stem in ("planner", "executor", "bc"):
                assert (directory / f"{stem}.json").exists(), f"{world.scene.name} {level}: no {stem} in {directory}"
            meta = DiffusionPlanner.load(directory).meta
            assert meta["dataset_id"] == table.dataset_id(level), (world.scene.name, level)


def test_every_scene_s_playground_model_is_shipped():
    """`launch.py --scene S` loads the scene's fast planner where it names one (the walker's since
    2026-12-18), so a scene naming one that is not shipped would fail to open."""
    for name, world in worlds().items():
        directory = world.scene.playground_checkpoint_dir
        for stem in ("planner", "executor"):
            assert (directory / f"{stem}.json").exists(), f"{name}: no {stem} in {directory}"
        if world.scene.fast_checkpoint is not None:
            assert DiffusionPlanner.load(directory).meta["scene"] == world.scene.name
