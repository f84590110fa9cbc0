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
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.maze.env import PointMazeEnv
from dog_core.worlds.maze.expert import WaypointController
from dog_core.worlds.maze.layouts import MazeLayout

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
