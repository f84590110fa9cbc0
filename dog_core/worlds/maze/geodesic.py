"""Distance through a maze: how far a point is from a target along the free floor, for `reach`.

Why: `reach` measures the straight-line distance to its target, and in a maze with inner walls
the straight line runs into a wall. Guided by it, a plan that starts behind a wall is pulled
against the wall, where every step along the corridor that leads round it first moves away from
the target: on D4RL's Medium maze 15 of 100 episodes ended pinned there (docs/d4rl.md). Measured
through the maze, every step along that corridor brings the plan closer. The field is computed
once per target on a grid (Dijkstra over 16 neighbours, walls grown by the ball's radius) and read
with bilinear interpolation, so its gradient reaches the plan like the straight line's did. Grid
points inside a wall hold the distance of the nearest free point plus `IN_WALL_SLOPE` times the
way out, so a plan step pushed into a wall is pulled back out the way it went in. Only layouts
with inner walls use it: on a floor without them, the straight line is the way.

The same grounding passes over plans whose next steps run through a wall when choosing which plan
to follow (`crosses_walls`, over `WALL_CHECK_STEPS`): on D4RL's Large maze the planner offers plans
that cut through a wall to the target's corridor; followed, they pressed the ball into the wall's
corner for the rest of the episode (docs/d4rl.md).
"""

from __future__ import annotations

import heapq
import math
from functools import lru_cache

import numpy as np
import torch

from dog_core.worlds.maze.layouts import MazeLayout
from dog_core.worlds.maze.mjcf import PARTICLE_RADIUS

RESOLUTION = 0.1
"""Metres between grid points."""
IN_WALL_SLOPE = 1.0
"""Metres of distance added per metre a point lies inside a wall (beyond the nearest free point's
distance). Steeper pushed plans out of walls harder but arrived later and held the goal less,
which cost the D4RL scores (docs/d4rl.md)."""
WALL_CHECK_STEPS = 8
"""Plan steps from the start whose path is checked for walls: the part the agent follows before
it replans, with room to spare; a plan that cuts through a wall further on is replanned before it
gets there (checking whole plans passed over nearly every plan on Large and chose worse ones)."""
_STEPS = [(di, dj) for di in range(-2, 3) for dj in range(-2, 3) if (di, dj) != (0, 0) and math.gcd(di, dj) == 1]


def _dijkstra(dist: np.ndarray, passable: np.ndarray) -> np.ndarray:
    """Relax `dist` (finite at the sources) over the grid's 16-neighbour moves through `passable`
    points; a knight's move needs both points it passes beside to be passable too."""
    nx, ny = dist.shape
    heap = [(float(dist[i, j]), i, j) for i, j in zip(*np.nonzero(np.isfinite(dist)))]
    heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for di, dj in _STEPS:
            a, b = i + di, j + dj
            if not (0 <= a < nx and 0 <= b < ny) or not passable[a, b]:
                continue
            if abs(di) == 2:
                beside = ((i + di // 2, j), (i + di // 2, b))
            elif abs(dj) == 2:
                beside = ((i, j + dj // 2), (a, j + dj // 2))
            elif di and dj:
                beside = ((a, j), (i, b))
            else:
                beside = ()
            if not all(passable[p, q] for p, q in beside):
                continue
            nd = d + RESOLUTION * math.hypot(di, dj)
            if nd < dist[a, b]:
                dist[a, b] = nd
                heapq.heappush(heap, (nd, a, b))
    return dist


class MazeDistance:
    """The grid over a layout's extent and which of its points the ball fits at."""

    def __init__(self, layout: MazeLayout) -> None:
        x0, y0, x1, y1 = layout.bounds
        self.origin = (x0, y0)
        self.xs = np.arange(x0, x1 + 1e-9, RESOLUTION)
        self.ys = np.arange(y0, y1 + 1e-9, RESOLUTION)
        self.free = np.array([[layout.is_free_point(x, y, PARTICLE_RADIUS) for y in self.ys] for x in self.xs])
        self.walls = torch.from_numpy(np.asarray(layout.walls, dtype=bool))

    def crosses_walls(self, xy: torch.Tensor) -> torch.Tensor:
        """Whether each path [B, H, 2] enters a wall cell, at its points or between them (points a
        quarter, half and three quarters of the way). The cells are not grown by the ball's
        radius: a path that grazes a corner is not a path through the wall."""
        from dog_core.goals.terms import path_points

        path = path_points(xy.detach())
        rows, cols = self.walls.shape
        i = torch.round(path[..., 0]).long().clamp(0, rows - 1)
        j = torch.round(path[..., 1]).long().clamp(0, cols - 1)
        return self.walls.to(path.device)[i, j].any(dim=1)

    def field(self, tx: float, ty: float) -> torch.Tensor:
        """[nx, ny] the distance from each grid point to (tx, ty) through the free floor."""
        dist = np.full(self.free.shape, np.inf)
        i = int(np.clip(round((tx - self.origin[0]) / RESOLUTION), 0, len(self.xs) - 1))
        j = int(np.clip(round((ty - self.origin[1]) / RESOLUTION), 0, len(self.ys) - 1))
        if not self.free[i, j]:  # the target's nearest free grid point
            cand = np.argwhere(self.free)
            k = np.argmin((self.xs[cand[:, 0]] - tx) ** 2 + (self.ys[cand[:, 1]] - ty) ** 2)
            i, j = map(int, cand[k])
        dist[i, j] = math.hypot(self.xs[i] - tx, self.ys[j] - ty)
        dist = _dijkstra(dist, self.free)
        # Grid points the target cannot be reached from (none in a connected maze) stay far.
        far = np.nanmax(np.where(np.isfinite(dist), dist, np.nan))
        dist = np.where(np.isfinite(dist), dist, far)
        # Inside walls: the nearest free point's distance plus the way out to it.
        free, blocked = np.argwhere(self.free), np.argwhere(~self.free)
        fx, fy, bx, by = self.xs[free[:, 0]], self.ys[free[:, 1]], self.xs[blocked[:, 0]], self.ys[blocked[:, 1]]
        for k in range(0, len(blocked), 1024):
            gap = np.hypot(bx[k : k + 1024, None] - fx[None], by[k : k + 1024, None] - fy[None])
            near = gap.argmin(axis=1)
            rows = blocked[k : k + 1024]
            dist[rows[:, 0], rows[:, 1]] = (
                dist[free[near, 0], free[near, 1]] + IN_WALL_SLOPE * gap[np.arange(len(rows)), near]
            )
        return torch.from_numpy(dist.astype(np.float32))

    def lookup(self, field: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The field at points (x, y) (any shape), bilinear between grid points, clamped to the grid."""
        nx, ny = field.shape
        fx = ((x - self.origin[0]) / RESOLUTION).clamp(0, nx - 1 - 1e-4)
        fy = ((y - self.origin[1]) / RESOLUTION).clamp(0, ny - 1 - 1e-4)
        i0, j0 = fx.detach().floor().long(), fy.detach().floor().long()
        wx, wy = fx - i0, fy - j0
        f = field.to(dtype=x.dtype, device=x.device)  # a no-op on the CPU
        top = f[i0, j0] * (1 - wy) + f[i0, j0 + 1] * wy
        bottom = f[i0 + 1, j0] * (1 - wy) + f[i0 + 1, j0 + 1] * wy
        return top * (1 - wx) + bottom * wx


@lru_cache(maxsize=8)
def maze_distance(layout_text: str, name: str) -> MazeDistance:
    """One grid per layout (keyed by its text), built once."""
    from dog_core.worlds.maze.layouts import parse_layout

    return MazeDistance(parse_layout(layout_text, name))


def has_inner_walls(layout: MazeLayout) -> bool:
    """Whether any wall cell lies off the layout's border."""
    return bool(layout.walls[1:-1, 1:-1].any())


@lru_cache(maxsize=256)
def _target_field(layout_text: str, name: str, tx: float, ty: float) -> torch.Tensor:
    return maze_distance(layout_text, name).field(tx, ty)


def reach_through_maze(goal, layout: MazeLayout):
    """`goal` (a Goal or a GoalBatch) with every plain `reach` on x and y measuring its distance
    through `layout`'s corridors; the goal itself where the layout has no inner walls or the goal
    no such term."""
    from dog_core.goals.batch import GoalBatch
    from dog_core.goals.goal import Goal
    from dog_core.goals.terms import Reach

    if not has_inner_walls(layout):
        return goal
    text, grid = layout.to_text(), maze_distance(layout.to_text(), layout.name)

    def ground(term):
        if type(term) is not Reach or set(term.targets) != {"x", "y"}:
            return term
        keys = list(term.targets)
        ix, iy = keys.index("x"), keys.index("y")
        field = _target_field(text, layout.name, round(term.targets["x"], 3), round(term.targets["y"], 3))
        return term.with_metric(
            lambda v: grid.lookup(field, v[..., ix], v[..., iy]),
            blocked=lambda v: grid.crosses_walls(v[:, : WALL_CHECK_STEPS + 1][..., [ix, iy]]),
        )

    def goal_of(g: Goal) -> Goal:
        terms = [ground(t) for t in g.terms]
        return g if all(a is b for a, b in zip(terms, g.terms)) else Goal(terms)

    if isinstance(goal, GoalBatch):
        out = [goal_of(g) for g in goal.goals]
        return goal if all(a is b for a, b in zip(out, goal.goals)) else GoalBatch(out)
    return goal_of(goal)
