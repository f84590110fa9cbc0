"""D4RL's generation policy: shortest grid paths followed by the PD waypoint controller."""

from __future__ import annotations

import numpy as np
import pytest

from dog_core.worlds.maze import LAYOUT_TEXTS, PointMazeEnv, get_layout
from dog_core.worlds.maze.expert import ShortestPaths, WaypointController, grid_distances


def farthest_pair(layout):
    best = None
    for a in layout.free_cells:
        dist = grid_distances(layout, a)
        b = tuple(int(v) for v in np.unravel_index(np.argmax(dist), dist.shape))
        if best is None or dist[b] > best[2]:
            best = (a, b, int(dist[b]))
    return best


def drive(layout_name: str, start, goal, noise: float, seed: int, max_steps: int) -> int | None:
    """Steps the controller needs from `start` to the goal cell's centre, or None if it never arrives."""
    layout = get_layout(layout_name)
    env = PointMazeEnv(layout)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(options={"start": start})
    x, y, vx, vy = (float(v) for v in obs)
    ctrl = WaypointController(layout, rng)
    ctrl.set_target(x, y, float(goal[0]), float(goal[1]))
    for t in range(max_steps):
        ax, ay, done = ctrl.action(x, y, vx, vy)
        if done:
            return t
        ax, ay = ax + noise * rng.normal(), ay + noise * rng.normal()
        x, y, vx, vy = env.advance(ax, ay)
        assert layout.is_free_point(x, y, 0.05), f"ball entered a wall at ({x:.2f}, {y:.2f})"
    return None


@pytest.mark.parametrize("layout_name", list(LAYOUT_TEXTS))
def test_controller_reaches_its_goal_cell_in_every_layout(layout_name):
    layout = get_layout(layout_name)
    a, b, cells = farthest_pair(layout)
    for start, goal in ((a, b), (b, a)):
        steps = drive(layout_name, start, goal, noise=0.0, seed=0, max_steps=60 * cells + 100)
        assert steps is not None, f"{layout_name}: never reached {goal} from {start}"
        # And with D4RL's action noise, still, if more slowly.
        steps = drive(layout_name, start, goal, noise=0.5, seed=1, max_steps=120 * cells + 200)
        assert steps is not None, f"{layout_name} (noisy): never reached {goal} from {start}"


def test_shortest_paths_are_shortest_and_legal():
    layout = get_layout("large")
    paths = ShortestPaths(layout)
    rng = np.random.default_rng(0)
    a, b, cells = farthest_pair(layout)
    path = paths.path(a, b, rng)
    assert len(path) == cells and path[-1] == b
    for p, q in zip([a] + path[:-1], path):
        assert abs(p[0] - q[0]) + abs(p[1] - q[1]) == 1 and layout.is_free_cell(*q)
    # Ties are broken at random: the open maze's corner-to-corner paths vary.
    open_ = ShortestPaths(get_layout("open"))
    variants = {tuple(open_.path((1, 1), (5, 5), rng)) for _ in range(20)}
    assert len(variants) > 5
