"""The maze described for a language model: its dims, its floor and walls, worked examples.

Why a module: the sheet is what the model knows of the maze (`dog_core.language`); it is written
from the layout itself, so every layout describes its own walls and extent.
"""

from __future__ import annotations

from dog_core.worlds.base import DimInfo, LanguageSheet
from dog_core.worlds.maze.layouts import MazeLayout

SPEED_LIMIT = 5.0
"""m/s: about the fastest the data's waypoint policy moves the ball."""


def wall_map(layout: MazeLayout) -> str:
    """The layout as rows of cells, the top row the largest y, x growing to the right: `#` a wall
    cell, `.` free floor; each cell (i, j) is 1 m square, centred at x = i, y = j."""
    rows, cols = layout.shape
    lines = [
        f"y={j:<2} " + " ".join("#" if layout.walls[i][j] else "." for i in range(rows)) for j in reversed(range(cols))
    ]
    lines.append("     " + " ".join(str(i % 10) for i in range(rows)) + "   (x)")
    return "\n".join(lines)


def maze_sheet(layout: MazeLayout) -> LanguageSheet:
    free = layout.free_cells
    x0, x1 = min(c[0] for c in free) - 0.5, max(c[0] for c in free) + 0.5
    y0, y1 = min(c[1] for c in free) - 0.5, max(c[1] for c in free) + 0.5
    xs = sorted({c[0] for c in free})
    ys = sorted({c[1] for c in free})
    cx, cy = xs[len(xs) // 2], ys[len(ys) // 2]
    task = (
        f"A ball rolls on the floor of a maze seen from above (layout {layout.name!r}); the planner "
        f"plans where it goes next. The free floor spans x {x0:g}..{x1:g} and y {y0:g}..{y1:g} "
        "(metres; x grows to the right, y grows upwards, so 'top right' is large x and large y). "
        "Wall cells are solid. The map, one character per 1 m cell:\n" + wall_map(layout)
    )
    dims = (
        DimInfo("x", "the ball's position, left to right", "m", x0, x1),
        DimInfo("y", "the ball's position, bottom to top", "m", y0, y1),
        DimInfo("vx", "the ball's velocity along x", "m/s", -SPEED_LIMIT, SPEED_LIMIT),
        DimInfo("vy", "the ball's velocity along y", "m/s", -SPEED_LIMIT, SPEED_LIMIT),
    )
    tx, ty = max(free, key=lambda c: c[0] + c[1])
    lx, ly = min(free, key=lambda c: c[0] + c[1])
    examples = (
        ("go to the top right corner", f"reach:x={tx},y={ty}", f"reach the free cell ({tx}, {ty}), the top right"),
        (
            "get to the top right but keep away from the middle",
            f"reach:x={tx},y={ty} ; avoid:circle,cx={cx},cy={cy},r=0.8,w=20",
            f"reach ({tx}, {ty}) while staying out of a 0.8 m circle round the centre ({cx}, {cy})",
        ),
        ("move as little as you can", "path_length:sign=1,every=4", "keep the path short: stay close"),
        ("wander far", "path_length:sign=-1,every=4", "make the path long: go far"),
        ("head down and to the right", "direction:dx=1,dy=-1,at=mean", "move along (1, -1), right and down"),
        (
            "line up with x = 2, anywhere vertically",
            f"partial:x={min(max(2, x0 + 0.5), x1 - 0.5):g}",
            "only x is asked; y is free",
        ),
        (
            "go to the bottom left slowly",
            f"reach:x={lx},y={ly} ; speed:sign=1,w=0.3",
            f"reach ({lx}, {ly}), the bottom left, with a light pull towards low speed",
        ),
    )
    return LanguageSheet(task=task, dims=dims, examples=examples)
