"""D4RL's maze2d generation policy: shortest paths over the cell grid, followed by a PD controller.

D4RL (scripts/generation/generate_maze2d_datasets.py, `WaypointController`) plans with
Q-iteration on the cell grid and follows the waypoints with action = 10 * (waypoint - position)
- 1 * velocity, clipped to [-1, 1]; a waypoint counts as reached within 0.1; on reaching the
target a new random target is drawn and the stream goes on. On a deterministic grid Q-iteration's
greedy path is a shortest path, so this module uses breadth-first distances instead, breaking
ties between equally short next cells at random (D4RL's argmax always takes the first, which
leaves the open maze's data needlessly lopsided). Intermediate waypoints are jittered by
uniform(-0.1, 0.1) per axis around the cell centre (D4RL jitters by -uniform(0, 0.2) around its
off-centre cell coordinates: the same spread).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from dog_core.worlds.maze.layouts import MazeLayout

P_GAIN = 10.0
D_GAIN = -1.0
SOLVE_THRESHOLD = 0.1
WAYPOINT_JITTER = 0.1


def grid_distances(layout: MazeLayout, goal: tuple[int, int]) -> np.ndarray:
    """BFS distance (in cells, 4-connected) from every cell to `goal`; -1 for walls/unreachable."""
    dist = np.full(layout.shape, -1, dtype=np.int32)
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        cell = queue.popleft()
        for nb in layout.neighbours(*cell):
            if dist[nb] < 0:
                dist[nb] = dist[cell] + 1
                queue.append(nb)
    return dist


class ShortestPaths:
    """Shortest cell paths between any two free cells, with random tie-breaking."""

    def __init__(self, layout: MazeLayout) -> None:
        self.layout = layout
        self._dist = {cell: grid_distances(layout, cell) for cell in layout.free_cells}

    def path(self, start: tuple[int, int], goal: tuple[int, int], rng: np.random.Generator) -> list[tuple[int, int]]:
        """Cells from `start` (excluded) to `goal` (included) along a shortest path."""
        dist = self._dist[goal]
        if dist[start] < 0:
            raise ValueError(f"cell {goal} is unreachable from {start}")
        cells = []
        cell = start
        while cell != goal:
            options = [nb for nb in self.layout.neighbours(*cell) if dist[nb] == dist[cell] - 1]
            cell = options[int(rng.integers(len(options)))] if len(options) > 1 else options[0]
            cells.append(cell)
        return cells


@dataclass
class WaypointController:
    """Follows a shortest grid path to a target point with D4RL's PD law.

    `action(x, y, vx, vy)` works on plain floats (the generator's hot loop) and returns the
    unclipped, noise-free PD action and whether the target is reached.
    """

    layout: MazeLayout
    rng: np.random.Generator
    p_gain: float = P_GAIN
    d_gain: float = D_GAIN
    solve_threshold: float = SOLVE_THRESHOLD

    def __post_init__(self) -> None:
        self.paths = ShortestPaths(self.layout)
        self.target = (0.0, 0.0)
        self._waypoints: list[tuple[float, float]] = []
        self._index = 0

    def set_target(self, x: float, y: float, tx: float, ty: float) -> None:
        """Plan from the ball's position (x, y) to the target point (tx, ty)."""
        start = self.layout.cell_of(x, y)
        if not self.layout.is_free_cell(*start):
            start = self._nearest_free_cell(x, y)
        goal = self.layout.cell_of(tx, ty)
        cells = self.paths.path(start, goal, self.rng)
        jitter = self.rng.uniform(-WAYPOINT_JITTER, WAYPOINT_JITTER, size=(len(cells), 2))
        self._waypoints = [(i + float(jx), j + float(jy)) for (i, j), (jx, jy) in zip(cells[:-1], jitter)]
        self._waypoints.append((tx, ty))
        self._index = 0
        self.target = (tx, ty)

    def action(self, x: float, y: float, vx: float, vy: float) -> tuple[float, float, bool]:
        tx, ty = self.target
        if (x - tx) ** 2 + (y - ty) ** 2 < self.solve_threshold**2:
            return self.p_gain * (tx - x) + self.d_gain * vx, self.p_gain * (ty - y) + self.d_gain * vy, True
        wx, wy = self._waypoints[self._index]
        if self._index < len(self._waypoints) - 1 and (x - wx) ** 2 + (y - wy) ** 2 < self.solve_threshold**2:
            self._index += 1
        return self.p_gain * (wx - x) + self.d_gain * vx, self.p_gain * (wy - y) + self.d_gain * vy, False

    def _nearest_free_cell(self, x: float, y: float) -> tuple[int, int]:
        cells = np.array(self.layout.free_cells, dtype=np.float64)
        k = int(np.argmin(((cells - (x, y)) ** 2).sum(axis=1)))
        return int(cells[k, 0]), int(cells[k, 1])
