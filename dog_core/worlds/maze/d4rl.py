"""D4RL's maze2d evaluation protocol, as Diffuser reports it, for the U-Maze, Medium and Large mazes.

Why its own module: the protocol fixes what a scenario leaves open. Every episode runs the layout's
full D4RL length (300 / 600 / 800 steps) with no end on arrival; the reward is D4RL's sparse one
(1 at each step whose position lies within 0.5 of the goal), summed over the episode and
normalised with D4RL's reference returns; starts are drawn as D4RL's reset draws them (any free or
goal cell, plus uniform position and normal velocity noise: `PointMazeEnv._random_start`).
Single-task: the goal is the layout's `G` cell. D4RL puts its target 0.2 m off the cell (its
offset between the grid and the world frame); this project centres cell (i, j) at (i, j) and takes
the cell's centre. Multi-task (Diffuser's "Multi2D"): each episode draws its own goal cell as
D4RL's `set_target` does (any free cell, plus uniform noise of 0.1).

DOG gets the goal only as a guidance term (`REACH_GOAL`), never as a conditioning input: the
planner is the unconditional model every other goal steers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.goals.batch import GoalBatch
from dog_core.planning.agent import Agent, AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.worlds.maze.env import RESET_POS_NOISE, TARGET_RADIUS, PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from dog_core.worlds.maze.layouts import MazeLayout

REFERENCE_RETURNS: dict[str, tuple[float, float]] = {
    "umaze": (23.85, 161.86),
    "medium": (13.13, 277.39),
    "large": (6.7, 273.99),
}
"""D4RL's (random, expert) returns of maze2d-{umaze,medium,large}-v1, its `ref_min_score` and
`ref_max_score`: a normalised score of 100 is the expert's waypoint controller."""

DIFFUSER_PUBLISHED: dict[str, dict[str, tuple[float, float | None]]] = {
    "umaze": {"single": (113.9, 3.1), "multi": (128.9, 1.8)},
    "medium": {"single": (121.5, 2.7), "multi": (127.2, 3.4)},
    "large": {"single": (123.0, 6.4), "multi": (132.1, 5.8)},
}
"""Diffuser's normalised scores (mean, standard error) from its paper's maze2d table."""

REACH_GOAL = "reach:x={x:.4g},y={y:.4g},at=mean"
"""The goal DOG is given: every plan step near the target (get there soon and stay), the return's
own shape; the plan's end alone (`at=end`) or its closest step (`at=any`) pass through the goal
and leave it (docs/d4rl.md)."""

PROTOCOLS = ("d4rl", "d4rl-multi")


@dataclass
class D4RLEpisodes:
    """The protocol's episodes: start states [E, 4] and targets [E, 2]."""

    starts: np.ndarray
    targets: np.ndarray


def draw_episodes(layout: MazeLayout, n: int, seed: int, multi: bool) -> D4RLEpisodes:
    """n starts drawn as D4RL's reset draws them (episode e from reset seed `seed + e`), and each
    episode's target: the layout's goal cell, or (multi) a free cell drawn as `set_target` does."""
    if not layout.goal_cells and not multi:
        raise DogError(f"layout {layout.name!r} has no goal cell (G): D4RL's single-task protocol needs one")
    env = PointMazeEnv(layout)
    starts, targets = [], []
    for e in range(n):
        obs, _ = env.reset(seed=seed + e)
        starts.append(obs.astype(np.float64))
        if multi:
            rng = np.random.default_rng([seed + e, 7])
            cell = layout.free_cells[int(rng.integers(len(layout.free_cells)))]
            targets.append(np.asarray(cell, np.float64) + rng.uniform(-RESET_POS_NOISE, RESET_POS_NOISE, 2))
        else:
            targets.append(np.asarray(layout.goal_cells[0], np.float64))
    return D4RLEpisodes(np.array(starts), np.array(targets))


def sparse_returns(states: np.ndarray, targets: np.ndarray, steps: int) -> np.ndarray:
    """Per episode, D4RL's return: the number of steps 1..`steps` whose position lies within
    `TARGET_RADIUS` of the target (the reward follows each step's new state)."""
    pos = states[:, 1 : steps + 1, :2]
    dist = np.linalg.norm(pos - targets[:, None], axis=-1)
    return (np.nan_to_num(dist, nan=np.inf) <= TARGET_RADIUS).sum(axis=1).astype(np.float64)


def normalised(returns: np.ndarray, layout: str) -> np.ndarray:
    lo, hi = REFERENCE_RETURNS[layout]
    return 100.0 * (np.asarray(returns, np.float64) - lo) / (hi - lo)


@dataclass
class ProtocolResult:
    episodes: D4RLEpisodes
    rollout: Rollout
    returns: np.ndarray
    scores: np.ndarray

    def summary(self, layout: str, multi: bool) -> dict:
        n = len(self.scores)
        published = DIFFUSER_PUBLISHED.get(layout, {}).get("multi" if multi else "single")
        return {
            "protocol": "d4rl-multi" if multi else "d4rl",
            "episodes": n,
            "return_mean": float(self.returns.mean()),
            "score_mean": float(self.scores.mean()),
            "score_stderr": float(self.scores.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
            "reached_rate": float((self.returns > 0).mean()),
            "reference_returns": list(REFERENCE_RETURNS[layout]),
            "diffuser_published": list(published) if published else None,
            "per_episode": {"return": self.returns.tolist(), "score": self.scores.tolist()},
        }


def run_protocol(
    layout: MazeLayout,
    episode_steps: int,
    planner,
    executor,
    n: int,
    settings: SamplerSettings,
    agent_config: AgentConfig,
    seed: int = 0,
    multi: bool = False,
) -> ProtocolResult:
    """n episodes of the protocol in one batch: every episode its full length, scored by D4RL."""
    if layout.name not in REFERENCE_RETURNS:
        raise DogError(
            f"--protocol d4rl: maze {layout.name!r} has no D4RL reference returns; "
            f"the protocol runs on {', '.join('maze2d-' + k for k in REFERENCE_RETURNS)}"
        )
    if n < 1:
        raise DogError(f"--episodes must be >= 1, got {n}")
    eps = draw_episodes(layout, n, seed, multi)
    dims = planner.state_dims
    goal = GoalBatch([parse_goal(REACH_GOAL.format(x=t[0], y=t[1]), dims) for t in eps.targets])
    batch = MazeEpisodes(PointMazeEnv(layout), eps.starts)
    agent = Agent(planner, executor, goal, settings, replace(agent_config, max_steps=episode_steps))
    rollout = agent.run(batch, seed=seed, done_fn=None)
    returns = sparse_returns(rollout.states, eps.targets, episode_steps)
    return ProtocolResult(eps, rollout, returns, normalised(returns, layout.name))
