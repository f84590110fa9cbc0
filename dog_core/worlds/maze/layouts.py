"""Maze layouts as text, parsed into a grid of walls and free cells.

A layout is rows of characters: `#` wall, `O` (or `G`, D4RL's goal marker, or a space) free.
Cell (row i, column j) is centred at world (x, y) = (i, j): this project centres cells at exactly
integer coordinates (D4RL's maze2d has them at (i - 0.2, j - 0.2) in observation coordinates, a
quirk of its body offset that its controller's rounding absorbs). So x runs down the rows and y
along the columns, as in D4RL.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from dog_core.errors import DogError

# The paper's training maze: a 5x5 block of free cells with no inner walls (D4RL's OPEN is 3x5).
OPEN = """
#######
#OOOOO#
#OOOOO#
#OOOOO#
#OOOOO#
#OOOOO#
#######
"""

# D4RL's maze2d layouts (d4rl/pointmaze/maze_model.py), goal markers kept as free cells.
UMAZE = """
#####
#GOO#
###O#
#OOO#
#####
"""

MEDIUM = """
########
#OO##OO#
#OO#OOO#
##OOO###
#OO#OOO#
#O#OO#O#
#OOO#OG#
########
"""

LARGE = """
############
#OOOO#OOOOO#
#O##O#O#O#O#
#OOOOOO#OOO#
#O####O###O#
#OO#O#OOOOO#
##O#O#O#O###
#OO#OOO#OGO#
############
"""

LAYOUT_TEXTS: dict[str, str] = {"open": OPEN, "umaze": UMAZE, "medium": MEDIUM, "large": LARGE}

_FREE_CHARS = {"O", "G", " ", "0"}
_WALL_CHARS = {"#", "1"}


@dataclass(frozen=True)
class MazeLayout:
    """A parsed maze: `walls[i, j]` is True where cell (i, j) is a wall."""

    name: str
    walls: np.ndarray = field(repr=False)
    goal_cells: tuple[tuple[int, int], ...] = ()
    """The cells marked `G` (D4RL's fixed evaluation goal), in row-major order."""

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.walls.shape[0]), int(self.walls.shape[1])

    @property
    def free_cells(self) -> list[tuple[int, int]]:
        """Free cells in row-major order; each is also its centre's world coordinates."""
        return [(int(i), int(j)) for i, j in np.argwhere(~self.walls)]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """World extent (x_min, y_min, x_max, y_max) of the whole grid, outer walls included."""
        rows, cols = self.shape
        return -0.5, -0.5, rows - 0.5, cols - 0.5

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The cell containing world point (x, y)."""
        return int(np.floor(x + 0.5)), int(np.floor(y + 0.5))

    def is_free_cell(self, i: int, j: int) -> bool:
        rows, cols = self.shape
        return 0 <= i < rows and 0 <= j < cols and not bool(self.walls[i, j])

    def is_free_point(self, x: float, y: float, radius: float = 0.0) -> bool:
        """Whether a disc of `radius` at (x, y) overlaps no wall cell."""
        if not np.isfinite(x) or not np.isfinite(y):
            return False
        i0, j0 = self.cell_of(x - radius, y - radius)
        i1, j1 = self.cell_of(x + radius, y + radius)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                if self.is_free_cell(i, j):
                    continue
                # Distance from the point to wall cell (i, j)'s square.
                dx = max(abs(x - i) - 0.5, 0.0)
                dy = max(abs(y - j) - 0.5, 0.0)
                if dx * dx + dy * dy < radius * radius or radius == 0.0:
                    return False
        return True

    def neighbours(self, i: int, j: int) -> list[tuple[int, int]]:
        """4-connected free neighbours of a cell."""
        out = []
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if self.is_free_cell(i + di, j + dj):
                out.append((i + di, j + dj))
        return out

    def to_text(self) -> str:
        return "\n".join("".join("#" if w else "O" for w in row) for row in self.walls)


def parse_layout(text: str, name: str = "custom") -> MazeLayout:
    """Parse layout text (rows separated by newlines or D4RL's backslashes) into a MazeLayout.

    Rejects, with a message naming the problem: ragged rows, unknown characters, a border that is
    not all wall (the ball would leave the world), no free cell, and free cells that are not all
    connected (the data generator could pick a goal it can never reach).
    """
    rows = [r for r in text.replace("\\", "\n").strip("\n").split("\n") if r.strip() != ""]
    if not rows:
        raise DogError(f"malformed layout {name!r}: it is empty")
    width = len(rows[0])
    for k, row in enumerate(rows):
        if len(row) != width:
            raise DogError(f"malformed layout {name!r}: row {k} has {len(row)} characters, row 0 has {width}")
        for c in row:
            if c not in _FREE_CHARS and c not in _WALL_CHARS:
                raise DogError(
                    f"malformed layout {name!r}: unknown character {c!r} in row {k} "
                    "(use '#' for walls, 'O' for free cells)"
                )
    walls = np.array([[c in _WALL_CHARS for c in row] for row in rows], dtype=bool)
    if walls.shape[0] < 3 or walls.shape[1] < 3:
        raise DogError(f"malformed layout {name!r}: it needs at least 3x3 cells")
    border = np.concatenate([walls[0], walls[-1], walls[:, 0], walls[:, -1]])
    if not border.all():
        raise DogError(f"malformed layout {name!r}: its border must be all walls ('#')")
    goals = tuple((i, j) for i, row in enumerate(rows) for j, c in enumerate(row) if c == "G")
    layout = MazeLayout(name=name, walls=walls, goal_cells=goals)
    free = layout.free_cells
    if not free:
        raise DogError(f"malformed layout {name!r}: it has no free cell")
    seen = {free[0]}
    queue = deque([free[0]])
    while queue:
        cell = queue.popleft()
        for nb in layout.neighbours(*cell):
            if nb not in seen:
                seen.add(nb)
                queue.append(nb)
    if len(seen) != len(free):
        lone = next(c for c in free if c not in seen)
        raise DogError(f"malformed layout {name!r}: free cell {lone} is cut off from cell {free[0]}")
    return layout


def get_layout(name: str) -> MazeLayout:
    """A built-in layout by name (`open`, `umaze`, `medium`, `large`)."""
    if name not in LAYOUT_TEXTS:
        raise DogError(f"unknown layout {name!r}; known layouts: {', '.join(LAYOUT_TEXTS)}")
    return parse_layout(LAYOUT_TEXTS[name], name=name)
