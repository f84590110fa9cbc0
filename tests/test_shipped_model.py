"""The shipped default for maze2d-open: loads, samples in seconds, plans are plausible, executor tracks."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from cli_runner import run_dog

from dog_core.data.loader import OfflineDataset
from dog_core.data.windows import FlatEpisodes, PlannerWindows
from dog_core.models.executor import load_executor
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.maze import PointMazeEnv, get_layout
from dog_core.worlds.maze.controller import PDController
from dog_core.worlds.maze.datasets import GenerateConfig, generate_stream
from dog_core.worlds.maze.tracking import track_waypoints
from dog_core.worlds.registry import get_scene

SCENE = get_scene("maze2d-open")
LAYOUT = get_layout("open")


@pytest.fixture(scope="module")
def planner() -> DiffusionPlanner:
    return DiffusionPlanner.load(SCENE.checkpoint_dir)


def test_shipped_files_are_small_and_describe_themselves(planner):
    for path in SCENE.checkpoint_dir.iterdir():
        assert path.stat().st_size < 10 * 1024 * 1024, path
    assert planner.state_dims == ("x", "y", "vx", "vy")
    assert planner.meta["dataset_id"] == "dog/maze2d-open-v0" and planner.meta["seed"] == 0
    assert planner.meta["train_steps"] >= 10_000 and "code_version" in planner.meta


def test_samples_in_seconds_with_step_zero_at_the_start(planner):
    start = (2.3, 3.7, 0.5, -0.2)
    t0 = time.perf_counter()
    plans = planner.sample(start, n_samples=64, seed=0, method="ddim", steps=20)
    assert time.perf_counter() - t0 < 20.0
    assert plans.shape == (64, planner.horizon, 4)
    np.testing.assert_array_equal(plans[:, 0], np.tile(np.float32(start), (64, 1)))


def test_unguided_plans_stay_in_the_maze_and_spread_out(planner):
    plans = planner.sample((3.0, 3.0), n_samples=64, seed=1)
    pts = plans[:, 1:, :2].reshape(-1, 2).astype(float)
    inside_walls = np.mean([not LAYOUT.is_free_point(x, y, 0.0) for x, y in pts])
    assert inside_walls < 0.01
    end_cells = {LAYOUT.cell_of(float(x), float(y)) for x, y in plans[:, -1, :2]}
    assert len(end_cells) >= 10  # a trained model's fan reaches many cells; a collapsed one does not
    # Consecutive states agree with the planned velocities (dataset windows: ~0.003 m).
    dp = plans[:, 1:, :2] - plans[:, :-1, :2]
    implied = 0.5 * (plans[:, 1:, 2:] + plans[:, :-1, 2:]) * planner.stride * 0.01
    assert np.linalg.norm(dp - implied, axis=-1).mean() < 0.03


def test_shipped_executor_tracks_dataset_trajectories(planner):
    stream = generate_stream(LAYOUT, GenerateConfig(steps=20_000, seed=123), progress=False)
    episodes = stream.episodes(1000)
    flat = FlatEpisodes.from_dataset(OfflineDataset("fresh", [o for o, _ in episodes], [a for _, a in episodes]))
    windows = PlannerWindows(flat, planner.horizon, planner.stride).sample(40, np.random.default_rng(0))
    env = PointMazeEnv(LAYOUT)
    learned = track_waypoints(env, windows, planner.stride, load_executor(SCENE.checkpoint_dir)).mean()
    pd = track_waypoints(env, windows, planner.stride, PDController()).mean()
    assert learned < 0.1 and learned < pd, (learned, pd)


def test_shipped_executor_pushes_towards_waypoints_out_of_its_reach():
    """A guided plan may ask for a next state faster than the data ever moves: the executor
    shrinks the step to its reach (direction kept) and pushes towards it, not somewhere arbitrary."""
    executor = load_executor(SCENE.checkpoint_dir)
    assert executor.reach is not None and executor.reach.shape == (4,)
    state = torch.tensor([[3.0, 3.0, 0.0, 0.0]] * 8)
    angles = torch.arange(8) * (2 * np.pi / 8)
    far = torch.stack([3 + 0.8 * torch.cos(angles), 3 + 0.8 * torch.sin(angles), 0 * angles, 0 * angles], 1)
    near = executor.reachable(state, far)
    step = near - state
    assert (step.abs() <= executor.reach + 1e-6).all()
    assert torch.allclose(
        step[:, :2] / step[:, :2].norm(dim=1, keepdim=True), torch.stack([angles.cos(), angles.sin()], 1), atol=1e-5
    )
    inside = state + 0.5 * executor.reach
    assert torch.equal(executor.reachable(state, inside), inside)  # a reachable waypoint is left alone
    action = executor.act(state, far)
    cos = (action * (far[:, :2] - state[:, :2])).sum(1) / (action.norm(dim=1) * 0.8)
    assert (cos > 0.9).all(), cos  # every action points at its far waypoint


def run_cli(*args):
    return run_dog(*args)


def test_sample_cli_writes_plans_in_physical_units(tmp_path):
    out = tmp_path / "plans.npz"
    r = run_cli(
        "sample",
        "--scene",
        "maze2d-open",
        "--start",
        "1.5",
        "4",
        "--samples",
        "8",
        "--seed",
        "2",
        "--method",
        "ddim",
        "--steps",
        "10",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    data = np.load(out)
    assert data["plans"].shape == (8, 64, 4) and list(data["dims"]) == ["x", "y", "vx", "vy"]
    np.testing.assert_allclose(data["plans"][:, 0, :2], [[1.5, 4.0]] * 8)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--start", "0", "0"], "inside a wall"),
        (["--start", "3", "3", "--samples", "0"], "--samples must be >= 1"),
        (["--start", "3", "3", "--checkpoint", "/nonexistent/ckpt"], "python -m dog_core train"),
        (["--start", "3", "3", "--method", "ddpm", "--steps", "5000"], "DDPM steps must be in 1..1000"),
        (["--start", "3", "3", "--steps", "0"], "steps must be >= 1"),  # not the default in disguise
    ],
)
def test_sample_cli_refuses_bad_input(tmp_path, args, message):
    r = run_cli("sample", *args, "--out", str(tmp_path / "x.npz"))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_sample_cli_refuses_an_output_it_would_not_write_as_named(tmp_path):
    r = run_cli("sample", "--start", "3", "3", "--out", str(tmp_path / "plans.txt"))  # np.savez would add .npz
    assert r.returncode == 2 and "the file must end in .npz" in r.stderr, r.stderr
    assert not list(tmp_path.iterdir())


def test_train_cli_refuses_a_missing_dataset(tmp_path, monkeypatch):
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "empty")}
    r = subprocess.run(
        [sys.executable, "-m", "dog_core", "train", "--dataset-id", "nobody/nothing-v0", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 2 and "not found" in r.stderr and "generate" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--planner-steps", "0"], "--planner-steps must be >= 1, got 0"),
        (["--executor-steps", "-3"], "--executor-steps must be >= 1, got -3"),
        (["--threads", "-1"], "--threads must be >= 0"),
    ],
)
def test_train_cli_refuses_bad_flags_before_reading_data(tmp_path, flags, message):
    r = run_cli("train", "--scene", "hopper", "--out", str(tmp_path / "m"), *flags)
    assert r.returncode == 2 and message in r.stderr and "not found" not in r.stderr, r.stderr
    (tmp_path / "file").write_text("")
    r = run_cli("train", "--scene", "hopper", "--out", str(tmp_path / "file"))
    assert r.returncode == 2 and "is a file; it must be the checkpoint folder" in r.stderr, r.stderr
