"""Training: the loss falls, a resumed run equals an uninterrupted one, checkpoints round-trip."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from dog_core.data.loader import OfflineDataset
from dog_core.models.executor import ExecutorConfig, load_executor
from dog_core.models.unet import UnetConfig
from dog_core.planning.planner import DiffusionPlanner
from dog_core.training.loop import LoopConfig
from dog_core.training.train import ExecutorTrainConfig, PlannerTrainConfig, train_executor, train_planner
from dog_core.worlds.maze import get_layout
from dog_core.worlds.maze.datasets import GenerateConfig, generate_stream
from dog_core.worlds.registry import get_scene

SCENE = get_scene("maze2d-open")


@pytest.fixture(scope="module")
def small_dataset() -> OfflineDataset:
    stream = generate_stream(get_layout("open"), GenerateConfig(steps=8000, seed=5), progress=False)
    episodes = stream.episodes(1000)
    return OfflineDataset("test/small-v0", [o for o, _ in episodes], [a for _, a in episodes])


def tiny_planner(steps: int, save_every: int = 1000) -> PlannerTrainConfig:
    return PlannerTrainConfig(
        unet=UnetConfig(dim=8, dim_mults=(1, 2), groups=4),
        horizon=16,
        stride=2,
        loop=LoopConfig(steps=steps, batch_size=32, lr=1e-3, ema_start=50, save_every=save_every, seed=1),
    )


def test_planner_loss_falls(small_dataset, tmp_path):
    result = train_planner(SCENE, small_dataset, tiny_planner(400), tmp_path, progress=False)
    first, last = np.mean(result.losses[:30]), np.mean(result.losses[-30:])
    # v-prediction's loss keeps an irreducible part at high noise; a broken loop stays near `first`.
    assert last < 0.8 * first, (first, last)
    planner = DiffusionPlanner.load(tmp_path)
    assert planner.meta["train_steps"] == 400 and planner.meta["dataset_id"] == "test/small-v0"
    assert planner.horizon == 16 and planner.stride == 2


def test_executor_loss_falls(small_dataset, tmp_path):
    config = ExecutorTrainConfig(
        executor=ExecutorConfig(hidden=64, layers=2, max_delta=2),
        loop=LoopConfig(steps=300, batch_size=128, lr=1e-3, ema_start=50, seed=1),
    )
    result = train_executor(SCENE, small_dataset, config, tmp_path, progress=False)
    # With T_a = 2 the next action's noise is not observable from (s, s'): the loss has a floor.
    assert np.mean(result.losses[-30:]) < 0.7 * np.mean(result.losses[:30])
    executor = load_executor(tmp_path)
    s = torch.tensor([[3.0, 3.0, 0.0, 0.0]])
    # Waypoints ahead in +x and behind in -x, within what the data moves in 2 steps: pushes that way.
    ahead = executor.act(s, torch.tensor([[3.01, 3.0, 0.5, 0.0]]))
    behind = executor.act(s, torch.tensor([[2.99, 3.0, -0.5, 0.0]]))
    assert ahead.shape == (1, 2) and ahead[0, 0] > 0.05 and ahead[0, 0] > behind[0, 0] + 0.1, (ahead, behind)
    assert executor.reach is not None and (executor.reach > 0).all()  # stored by training


def test_resumed_training_equals_uninterrupted(small_dataset, tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    train_planner(SCENE, small_dataset, tiny_planner(40, save_every=20), straight, progress=False)
    train_planner(SCENE, small_dataset, tiny_planner(20, save_every=20), split, progress=False)
    resumed = train_planner(SCENE, small_dataset, tiny_planner(40, save_every=20), split, progress=False)
    assert resumed.resumed_from == 20
    a, b = DiffusionPlanner.load(straight).model.state_dict(), DiffusionPlanner.load(split).model.state_dict()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    # Other settings than the saved run's are refused, not silently mixed.
    other = replace(tiny_planner(40, save_every=20), loop=replace(tiny_planner(40).loop, lr=5e-4, save_every=20))
    with pytest.raises(ValueError, match="other training settings"):
        train_planner(SCENE, small_dataset, other, split, progress=False)


def test_checkpoint_reloads_bit_exactly(small_dataset, tmp_path):
    result = train_planner(SCENE, small_dataset, tiny_planner(30), tmp_path, progress=False)
    assert result.steps == 30
    p1, p2 = DiffusionPlanner.load(tmp_path), DiffusionPlanner.load(tmp_path)
    for key, value in p1.model.state_dict().items():
        assert torch.equal(value, p2.model.state_dict()[key])
    a = p1.sample((3.0, 3.0), n_samples=4, seed=7, method="ddim", steps=10)
    b = p2.sample((3.0, 3.0), n_samples=4, seed=7, method="ddim", steps=10)
    np.testing.assert_array_equal(a, b)
