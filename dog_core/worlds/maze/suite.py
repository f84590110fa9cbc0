"""A generated held-out suite of maze cases: random starts and targets, obstacles across the way,
partial goals, headings and weighted mixes, drawn from a seed on any layout.

The generator is versioned (`SUITE_VERSION`): a (version, seed, layout) names the same cases
later. Every case is feasible: its start and target are on the free floor and clear of every
obstacle, and a path for the ball exists round the obstacles (a flood fill of the free floor at
`GRID` m resolution with the ball's clearance). Obstacles are solid; each case's goal carries its
avoid terms through the world's `obstacle_avoid` like any other goal.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from dog_core.errors import DogError
from dog_core.shapes import Box, Circle, Shape
from dog_core.worlds.maze.env import PARTICLE_RADIUS
from dog_core.worlds.maze.layouts import MazeLayout

SUITE_VERSION = 1
FAMILIES = ("reach", "obstacles", "partial", "heading", "mix")
GRID = 0.1
CLEARANCE = PARTICLE_RADIUS + 0.05
"""How far from walls and obstacles the ball's centre must stay on a feasible path (m)."""
MIN_TRAVEL = 1.5
"""Metres between a case's start and its target (or its partial value, or its free heading)."""
TRIES = 200


@dataclass(frozen=True)
class SuiteCase:
    """One case: its family, start (x, y), goal spec and solid obstacle specs."""

    family: str
    start: tuple[float, float]
    goal: str
    obstacles: tuple[str, ...] = ()
    version: int = SUITE_VERSION
    """The generator that drew it (a seed names the same cases only under the same version)."""

    def to_dict(self) -> dict:
        return {"family": self.family, "start": list(self.start), "goal": self.goal, "obstacles": list(self.obstacles)}


def _free(layout: MazeLayout, shapes: list[Shape], x: float, y: float, clearance: float = CLEARANCE) -> bool:
    return layout.is_free_point(x, y, clearance) and all(s.distance(x, y) > clearance for s in shapes)


def path_exists(layout: MazeLayout, shapes: list[Shape], a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the ball can get from a to b round walls and `shapes` (8-connected flood fill)."""
    x0, y0, x1, y1 = layout.bounds
    xs, ys = np.arange(x0, x1 + 1e-9, GRID), np.arange(y0, y1 + 1e-9, GRID)
    free = np.array([[_free(layout, shapes, x, y) for y in ys] for x in xs])

    def cell(p):
        return int(round((p[0] - x0) / GRID)), int(round((p[1] - y0) / GRID))

    start, goal = cell(a), cell(b)
    free[start] = free[goal] = True  # the endpoints themselves were checked with the ball's radius
    seen, todo = {start}, deque([start])
    while todo:
        i, j = todo.popleft()
        if (i, j) == goal:
            return True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                n = (i + di, j + dj)
                if n not in seen and 0 <= n[0] < len(xs) and 0 <= n[1] < len(ys) and free[n]:
                    seen.add(n)
                    todo.append(n)
    return False


def _point(layout: MazeLayout, rng: np.random.Generator, shapes: list[Shape] = ()) -> tuple[float, float]:
    cells = layout.free_cells
    for _ in range(TRIES):
        i, j = cells[rng.integers(len(cells))]
        x, y = float(i + rng.uniform(-0.35, 0.35)), float(j + rng.uniform(-0.35, 0.35))
        if _free(layout, list(shapes), x, y, PARTICLE_RADIUS + 0.1):
            return round(x, 2), round(y, 2)
    raise DogError("could not place a point on the free floor")


def _pair(layout: MazeLayout, rng: np.random.Generator) -> tuple[tuple[float, float], tuple[float, float]]:
    for _ in range(TRIES):
        a, b = _point(layout, rng), _point(layout, rng)
        if np.hypot(b[0] - a[0], b[1] - a[1]) >= MIN_TRAVEL:
            return a, b
    raise DogError(f"no start and target {MIN_TRAVEL} m apart on this layout")


def _obstacle_between(rng: np.random.Generator, a, b) -> Shape:
    """A circle, a box, or a wall 2-2.5 m long set across the way, near the segment a-b."""
    a, b = np.array(a), np.array(b)
    d = b - a
    u = d / np.linalg.norm(d)
    n = np.array([-u[1], u[0]])
    c = a + rng.uniform(0.35, 0.65) * d + rng.uniform(-0.3, 0.3) * n
    kind = rng.choice(["circle", "box", "wall"])
    if kind == "circle":
        return Circle(round(float(c[0]), 2), round(float(c[1]), 2), round(float(rng.uniform(0.3, 0.7)), 2))
    if kind == "box":
        hx, hy = rng.uniform(0.2, 0.6, size=2)
    else:  # across the way: long along the normal of a-b, thin along it
        length, thick = rng.uniform(2.0, 2.5), rng.uniform(0.2, 0.4)
        hx, hy = (thick / 2, length / 2) if abs(n[1]) > abs(n[0]) else (length / 2, thick / 2)
    return Box(*(round(float(v), 2) for v in (c[0] - hx, c[1] - hy, c[0] + hx, c[1] + hy)))


def _reach(target) -> str:
    return f"reach:x={target[0]:g},y={target[1]:g},at=any"


def _case(family: str, layout: MazeLayout, rng: np.random.Generator) -> SuiteCase | None:
    if family == "reach":
        a, b = _pair(layout, rng)
        return SuiteCase(family, a, _reach(b))
    if family in ("obstacles", "mix"):
        a, b = _pair(layout, rng)
        shapes = [_obstacle_between(rng, a, b) for _ in range(rng.integers(1, 3) if family == "obstacles" else 1)]
        x0, y0, x1, y1 = layout.bounds
        inside = all(x0 < s.bounds[0] and s.bounds[2] < x1 and y0 < s.bounds[1] and s.bounds[3] < y1 for s in shapes)
        if not inside or not all(_free(layout, shapes, *p, PARTICLE_RADIUS + 0.1) for p in (a, b)):
            return None
        if not path_exists(layout, shapes, a, b):
            return None
        goal = _reach(b)
        if family == "mix":
            goal += f" ; speed:sign=1,w={rng.uniform(0.05, 0.5):.2f}"
        return SuiteCase(family, a, goal, tuple(s.to_spec() for s in shapes))
    if family == "partial":
        a = _point(layout, rng)
        dim = int(rng.integers(2))
        free = np.array(layout.free_cells, dtype=float)[:, dim]
        v = round(float(rng.uniform(free.min(), free.max())), 2)
        if abs(v - a[dim]) < MIN_TRAVEL:
            return None
        return SuiteCase(family, a, f"partial:{'xy'[dim]}={v:g}")
    # heading: a direction with free floor at least MIN_TRAVEL m along it from the start
    a = _point(layout, rng)
    angle = rng.uniform(0, 2 * np.pi)
    u = np.array([np.cos(angle), np.sin(angle)])
    if not all(layout.is_free_point(*(np.array(a) + s * u), PARTICLE_RADIUS) for s in np.linspace(0, MIN_TRAVEL, 16)):
        return None
    return SuiteCase(family, a, f"direction:dx={u[0]:.3f},dy={u[1]:.3f},at=mean")


def random_cases(layout: MazeLayout, families: tuple[str, ...], per_family: int, seed: int) -> list[SuiteCase]:
    """`per_family` feasible cases of each family, drawn from (SUITE_VERSION, seed, family)."""
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        raise DogError(f"unknown suite family {', '.join(unknown)}; known: {', '.join(FAMILIES)}")
    cases = []
    for family in families:
        rng = np.random.default_rng([SUITE_VERSION, seed, FAMILIES.index(family)])
        made, tries = [], 0
        while len(made) < per_family and tries < per_family * 50:
            tries += 1
            case = _case(family, layout, rng)
            if case is not None:
                made.append(case)
        if len(made) < per_family:
            raise DogError(f"the suite placed only {len(made)} of {per_family} {family} cases on this layout")
        cases += made
    return cases
