"""`python -m dog_core generate`: a Minari dataset that loads back, and clean refusals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import minari
import numpy as np
import pytest
from cli_runner import run_dog
from gymnasium.envs.registration import EnvSpec
from minari.data_collector import EpisodeBuffer

from dog_core.data.loader import OfflineDataset, load_offline_dataset, pointmaze_to_dog_frame, union_of
from dog_core.errors import DogError
from dog_core.worlds.maze import get_layout
from dog_core.worlds.maze.datasets import GenerateConfig, generate_stream, summarize


def run_cli(*args, env=None):
    return run_dog(*args, env=env)


def test_generate_writes_a_dataset_that_loads_back(minari_root):
    out = run_cli(
        "generate",
        "--scene",
        "maze2d-umaze",
        "--steps",
        "2500",
        "--seed",
        "3",
        "--dataset-id",
        "test/umaze-v0",
        "--episode-steps",
        "1000",
        "--quiet",
        env={**os.environ, "MINARI_DATASETS_PATH": str(minari_root)},
    )
    assert out.returncode == 0, out.stderr
    assert "episodes: 3" in out.stdout and "free cells visited" in out.stdout and "p50" in out.stdout
    dataset = minari.load_dataset("test/umaze-v0")
    assert dataset.total_steps == 2500 and dataset.total_episodes == 3
    episodes = list(dataset.iterate_episodes())
    assert [len(e.actions) for e in episodes] == [1000, 1000, 500]
    assert episodes[0].observations.shape == (1001, 4)
    # Episodes are cut from one continuous stream.
    np.testing.assert_array_equal(episodes[0].observations[-1], episodes[1].observations[0])
    assert np.abs(episodes[0].actions).max() <= 1.0
    layout = get_layout("umaze")
    assert all(layout.is_free_point(float(x), float(y), 0.05) for x, y in episodes[1].observations[:, :2])
    # The same seed gives the same data; the env is recoverable from the dataset.
    stream = generate_stream(layout, GenerateConfig(steps=2500, seed=3), progress=False)
    np.testing.assert_array_equal(stream.observations[:1001], episodes[0].observations)
    env = dataset.recover_environment()
    assert env.reset(seed=0)[0].shape == (4,)
    loaded = load_offline_dataset("test/umaze-v0")
    assert loaded.num_steps == 2500 and loaded.state_dim == 4


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scene", "maze2d-spiral"], "unknown scene 'maze2d-spiral'"),
        (["--steps", "0"], "--steps must be a positive"),
        (["--dataset-id", "not an id!"], "malformed dataset id"),
        (["--dataset-id", "test/noversion"], "malformed dataset id"),  # minari itself raised a TypeError
        (["--action-noise", "nan"], "--action-noise"),
        (["--dataset-id", "dog/hopper-medium-v0"], "generate --scene hopper --level medium"),
    ],
)
def test_generate_refuses_bad_input_in_one_line(minari_root, args, message):
    out = run_cli(
        "generate", "--steps", "100", "--quiet", *args, env={**os.environ, "MINARI_DATASETS_PATH": str(minari_root)}
    )
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "dataset_id, command",
    [
        ("dog/hopper-medium-replay-v0", "generate --scene hopper --level medium-replay"),
        ("dog/maze2d-umaze-v0", "generate --scene maze2d-umaze`"),
        ("someone/else-v0", "generate --scene SCENE --dataset-id someone/else-v0"),
    ],
)
def test_a_missing_dataset_names_the_command_that_makes_it(minari_root, dataset_id, command):
    from dog_core.worlds.registry import load_dataset

    with pytest.raises(DogError, match="not found") as err:
        load_dataset(dataset_id)
    assert command in str(err.value)


def test_generate_refuses_existing_and_unwritable_ids(minari_root, tmp_path):
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root)}
    assert run_cli("generate", "--steps", "100", "--quiet", "--dataset-id", "test/a-v0", env=env).returncode == 0
    out = run_cli("generate", "--steps", "100", "--quiet", "--dataset-id", "test/a-v0", env=env)
    assert out.returncode == 2 and "already exists" in out.stderr and "Traceback" not in out.stderr
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root): cannot test an unwritable root")
        out = run_cli(
            "generate", "--steps", "100", "--quiet", env={**os.environ, "MINARI_DATASETS_PATH": str(locked / "sub")}
        )
        assert out.returncode == 2 and "Traceback" not in out.stderr
    finally:
        locked.chmod(0o700)


def test_generate_refuses_a_root_that_is_a_file(minari_root, tmp_path):
    # Works even as root: a regular file cannot hold datasets.
    blocker = tmp_path / "blocker"
    blocker.write_text("not a directory")
    out = run_cli("generate", "--steps", "100", "--quiet", env={**os.environ, "MINARI_DATASETS_PATH": str(blocker)})
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_generate_leaves_no_dataset(minari_root, sig):
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "dog_core", "generate", "--steps", "50000000", "--dataset-id", "test/big-v0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,  # SIGINT as in a terminal, even when the suite runs as a background job
        text=True,
        env=env,
    )
    first = proc.stderr.read(1)  # tqdm's first bar: imports are done and generation has begun
    time.sleep(1.0)  # well into generation (on a loaded machine a fixed sleep may land in the imports)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    err = first + err
    assert proc.returncode == 130, err
    assert "interrupted" in err
    with pytest.raises(FileNotFoundError):
        minari.load_dataset("test/big-v0")
    with pytest.raises(DogError, match="not found"):
        load_offline_dataset("test/big-v0")


def test_full_dataset_visits_every_free_cell_of_open():
    """The paper's 1M-step dataset on `open` covers the whole 5x5 maze."""
    layout = get_layout("open")
    stream = generate_stream(layout, GenerateConfig(steps=1_000_000, seed=0), progress=False)
    summary = summarize(layout, stream, 1000)
    assert summary.free_cells_visited == 1.0 and summary.episodes == 1000
    assert summary.targets_reached > 1000
    # Every cell is visited often, not just touched.
    cells = np.floor(stream.observations[:, :2] + 0.5).astype(int)
    counts = np.zeros(layout.shape, int)
    np.add.at(counts, (cells[:, 0], cells[:, 1]), 1)
    assert counts[1:6, 1:6].min() > 0.2 * counts[1:6, 1:6].mean()


def test_dict_observation_pointmaze_dataset_loads_in_our_frame(minari_root):
    """A D4RL/Gymnasium-Robotics PointMaze-style dataset (dict obs, centred frame) converts."""
    maze_map = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
    # In PointMaze's frame cell (i, j) of this 5x5 map is centred at (j - 2, 2 - i).
    cells = [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3)]
    gr_xy = np.array([[j - 2.0, 2.0 - i] for i, j in cells], dtype=np.float64)
    gr_vel = np.array([[1.0, 0.0]] * 5)
    observation = np.concatenate([gr_xy, gr_vel], axis=1)
    obs = {"observation": observation, "achieved_goal": gr_xy, "desired_goal": np.repeat(gr_xy[-1:], 5, 0)}
    space = gym.spaces.Dict(
        {
            "observation": gym.spaces.Box(-np.inf, np.inf, (4,), np.float64),
            "achieved_goal": gym.spaces.Box(-np.inf, np.inf, (2,), np.float64),
            "desired_goal": gym.spaces.Box(-np.inf, np.inf, (2,), np.float64),
        }
    )
    buffer = EpisodeBuffer(
        id=0,
        observations=obs,
        actions=np.zeros((4, 2)),
        rewards=np.zeros(4),
        terminations=np.zeros(4, bool),
        truncations=np.array([0, 0, 0, 1], bool),
    )
    minari.create_dataset_from_buffers(
        "D4RL/pointmaze/tiny-v0", [buffer], observation_space=space, action_space=gym.spaces.Box(-1, 1, (2,))
    )
    meta = minari_root / "D4RL" / "pointmaze" / "tiny-v0" / "data" / "metadata.json"
    data = json.loads(meta.read_text())
    data["env_spec"] = EnvSpec(
        "PointMaze_UMaze-v3",
        entry_point="gymnasium_robotics.envs.maze.point_maze:PointMazeEnv",
        kwargs={"maze_map": maze_map},
    ).to_json()
    meta.write_text(json.dumps(data))
    loaded = load_offline_dataset("D4RL/pointmaze/tiny-v0")
    states = loaded.observations[0]
    np.testing.assert_allclose(states[:, :2], np.array(cells, dtype=np.float32), atol=1e-6)
    np.testing.assert_allclose(states[:, 2:], [[0.0, 1.0]] * 5)  # +x there is +y (column) here
    np.testing.assert_allclose(pointmaze_to_dog_frame(observation, maze_map), states)


def _default_sigint() -> None:
    """A background job's children start with SIGINT ignored (and then Python never raises
    KeyboardInterrupt): restore the default so the child sees Ctrl-C as a user's terminal sends it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _episodes(name: str, n: int, dim: int, ret: float | None) -> OfflineDataset:
    obs = [np.full((4, dim), k, np.float32) for k in range(n)]
    acts = [np.zeros((3, 2), np.float32) for _ in range(n)]
    return OfflineDataset(name, obs, acts, None if ret is None else np.full(n, ret))


def test_union_of_datasets_keeps_every_episode_and_return():
    u = union_of([_episodes("a", 2, 4, 1.0), _episodes("b", 3, 4, 2.0)])
    assert u.dataset_id == "a+b" and u.num_episodes == 5 and u.num_steps == 15
    np.testing.assert_array_equal(u.returns, [1, 1, 2, 2, 2])
    assert union_of([_episodes("a", 2, 4, 1.0), _episodes("b", 1, 4, None)]).returns is None
    with pytest.raises(DogError, match="different state sizes"):
        union_of([_episodes("a", 1, 4, None), _episodes("b", 1, 11, None)])
