"""The offline dataset: one long stream of D4RL's maze2d generation policy, cut into episodes.

As in D4RL, the ball never resets: on reaching its target a new random target (a free cell plus
uniform(-0.1, 0.1) noise) is drawn and the stream goes on, with N(0, 0.5) noise on every action
(D4RL's "noisy" policy, which its published maze2d datasets use). The stream is cut into
episodes of `episode_steps` steps; consecutive episodes join physically (episode k's last
observation is episode k+1's first). D4RL cuts at its env time limit (150 steps for its small
open maze) and at every arrival; we cut longer (1000 by default) because a planner window of
H states at stride k must fit inside one episode, and shorter episodes throw windows away.
The data carries no goals: the policy's targets are not stored.
"""

from __future__ import annotations

import math
import os
import shutil
import warnings
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from dog_core.data.waypoints import WaypointController
from dog_core.envs.layouts import MazeLayout
from dog_core.envs.point_maze import PointMazeEnv
from dog_core.errors import DogError
from dog_core.scenes import Scene

TARGET_NOISE = 0.1


@dataclass(frozen=True)
class GenerateConfig:
    """How to generate a maze dataset."""

    steps: int = 1_000_000
    """Env steps in the whole stream."""
    seed: int = 0
    """Seeds the start state, the targets, the tie-breaks and the action noise."""
    action_noise: float = 0.5
    """Std of the Gaussian noise added to each action before clipping (D4RL's noisy policy)."""
    episode_steps: int = 1000
    """Length of the episodes the stream is cut into (the last one may be shorter)."""

    def __post_init__(self) -> None:
        if self.steps <= 0:
            raise DogError(f"--steps must be a positive number of env steps, got {self.steps}")
        if self.episode_steps <= 0:
            raise DogError(f"--episode-steps must be positive, got {self.episode_steps}")
        if not (self.action_noise >= 0 and math.isfinite(self.action_noise)):
            raise DogError(f"--action-noise must be a finite number >= 0, got {self.action_noise}")


@dataclass
class Stream:
    """One physically continuous stream: observations[t+1] follows actions[t] from observations[t]."""

    observations: np.ndarray  # [steps + 1, 4] float32
    actions: np.ndarray  # [steps, 2] float32
    targets_reached: int = 0

    def episodes(self, episode_steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """(observations [T+1, D], actions [T, A]) per episode of at most `episode_steps` steps."""
        out = []
        n = len(self.actions)
        for start in range(0, n, episode_steps):
            end = min(start + episode_steps, n)
            out.append((self.observations[start : end + 1], self.actions[start:end]))
        return out


def generate_stream(layout: MazeLayout, config: GenerateConfig, progress: bool = True) -> Stream:
    """Run the generation policy for `config.steps` steps in a fresh maze."""
    env = PointMazeEnv(layout=layout)
    rng = np.random.default_rng(config.seed)
    obs, _ = env.reset(seed=config.seed)
    x, y, vx, vy = (float(v) for v in obs)
    controller = WaypointController(layout, rng)
    free = np.array(layout.free_cells, dtype=np.float64)

    def new_target() -> None:
        cell = free[int(rng.integers(len(free)))]
        tx, ty = cell + rng.uniform(-TARGET_NOISE, TARGET_NOISE, 2)
        controller.set_target(x, y, float(tx), float(ty))

    new_target()
    n = config.steps
    observations = np.empty((n + 1, 4), dtype=np.float32)
    actions = np.empty((n, 2), dtype=np.float32)
    observations[0] = (x, y, vx, vy)
    block = 10_000
    reached = 0
    bar = tqdm(total=n, unit="step", unit_scale=True, desc="generate", disable=not progress)
    try:
        for start in range(0, n, block):
            stop = min(start + block, n)
            noise = (
                rng.normal(0.0, config.action_noise, size=(stop - start, 2))
                if config.action_noise > 0
                else np.zeros((stop - start, 2))
            )
            noise_list = noise.tolist()
            for t in range(start, stop):
                ax, ay, done = controller.action(x, y, vx, vy)
                nx, ny = noise_list[t - start]
                ax = min(max(ax + nx, -1.0), 1.0)
                ay = min(max(ay + ny, -1.0), 1.0)
                actions[t] = (ax, ay)
                x, y, vx, vy = env.advance(ax, ay)
                observations[t + 1] = (x, y, vx, vy)
                if done:
                    reached += 1
                    new_target()
            bar.update(stop - start)
    finally:
        bar.close()
    return Stream(observations=observations, actions=actions, targets_reached=reached)


@dataclass
class StreamSummary:
    """What `generate` prints at the end."""

    episodes: int
    steps: int
    targets_reached: int
    free_cells_visited: float
    speed_percentiles: dict[str, float] = field(default_factory=dict)

    def lines(self) -> list[str]:
        p = self.speed_percentiles
        return [
            f"episodes: {self.episodes}",
            f"steps: {self.steps}",
            f"targets reached: {self.targets_reached}",
            f"free cells visited: {100 * self.free_cells_visited:.1f}%",
            "speed |v| percentiles: " + ", ".join(f"{k} {v:.2f}" for k, v in p.items()),
        ]


def summarize(layout: MazeLayout, stream: Stream, episode_steps: int) -> StreamSummary:
    """Episodes, steps, fraction of free cells visited and speed percentiles of a stream."""
    pos = stream.observations[:, :2].astype(np.float64)
    cells = {(int(i), int(j)) for i, j in np.floor(pos + 0.5).astype(np.int64)}
    free = set(layout.free_cells)
    speed = np.linalg.norm(stream.observations[:, 2:4], axis=1)
    pct = {f"p{q}": float(np.percentile(speed, q)) for q in (5, 25, 50, 75, 95)}
    n = len(stream.actions)
    return StreamSummary(
        episodes=math.ceil(n / episode_steps),
        steps=n,
        targets_reached=stream.targets_reached,
        free_cells_visited=len(cells & free) / len(free),
        speed_percentiles=pct,
    )


def check_dataset_id_free(dataset_id: str) -> None:
    """Fail early, before generating, if the id is malformed, taken, or its root unwritable."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage.datasets_root_dir import get_dataset_path

    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise DogError(f"malformed dataset id {dataset_id!r}: ids look like namespace/name-v0") from None
    root = os.environ.get("MINARI_DATASETS_PATH") or os.path.join(os.path.expanduser("~"), ".minari", "datasets")
    try:
        path = get_dataset_path(dataset_id)
    except OSError as e:
        raise DogError(f"cannot create the Minari root {root}: {e.strerror}") from None
    if path.exists():
        raise DogError(
            f"dataset {dataset_id!r} already exists at {path}; pick another --dataset-id or delete it "
            f"(minari delete {dataset_id})"
        )
    probe = path.parent
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        raise DogError(f"cannot write dataset {dataset_id!r}: {probe} is not writable")


def write_minari_dataset(
    dataset_id: str,
    scene: Scene,
    episodes: list[tuple[np.ndarray, np.ndarray]],
    description: str,
    algorithm_name: str,
) -> None:
    """Write episodes as a Minari dataset; on any failure or Ctrl-C, remove what was written."""
    from minari.data_collector import EpisodeBuffer

    check_dataset_id_free(dataset_id)
    buffers = []
    for k, (obs, act) in enumerate(episodes):
        t = len(act)
        trunc = np.zeros(t, dtype=bool)
        trunc[-1] = True
        buffers.append(
            EpisodeBuffer(
                id=k,
                observations=obs,
                actions=act,
                rewards=np.zeros(t, dtype=np.float64),
                terminations=np.zeros(t, dtype=bool),
                truncations=trunc,
            )
        )
    env = scene.make_env()
    env.spec = _env_spec(scene)
    create_dataset_or_nothing(
        dataset_id,
        buffers,
        env=env,
        eval_env=env.spec,
        algorithm_name=algorithm_name,
        code_permalink="dog_core/data/generate.py",
        description=description,
    )


def create_dataset_or_nothing(dataset_id: str, buffers: list, **minari_kwargs) -> None:
    """`minari.create_dataset_from_buffers`, with the project as author; on any failure or Ctrl-C
    the half-written dataset is removed, and a disk error becomes a one-line DogError."""
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    path = get_dataset_path(dataset_id)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*author_email.*", category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=buffers, author="DOG Playground", **minari_kwargs
            )
    except BaseException as e:
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(e, OSError):
            raise DogError(f"could not write dataset {dataset_id!r} at {path}: {e}") from None
        raise


def _env_spec(scene: Scene):
    import gymnasium as gym

    return gym.spec(scene.env_id)
