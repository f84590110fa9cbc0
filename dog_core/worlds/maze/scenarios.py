"""The paper's maze scenarios (its maze figure), each a goal spec and solid obstacles; success is
the goal's own test (reach: within 0.5 at some step; partial: within 0.3 at the end; direction:
the end 1 m or more to the right-bottom; every solid obstacle untouched).

Each scenario carries the agent settings it was measured with (`Scenario.agent`): warm-started
replans for all but move-faraway and the unguided baseline, whose warm plans carry each replan's
push towards speed into the next (path 0.83x unguided warm against 1.49x cold); lookahead 1 for
move-faraway, whose faster plans push the ball harder that way, 0 for the rest, where it cut
corners (docs/maze.md).

All start from the centre of the open maze, (3, 3), with x and y both running 1..5 over the free
cells. "Right-bottom" is +x, -y as the figure draws it (x to the right, y up). The obstacles of
zero-shot and hybrid reach the planner as avoid terms with the maze's `obstacle_avoid`, as every
solid obstacle does. Other layouts get `layout_scenarios` (the paper's nine are the open maze's).
"""

from __future__ import annotations

import numpy as np

from dog_core.worlds.base import Scenario, pick_scenarios

PAPER_START = (3.0, 3.0)


def final_positions(states: np.ndarray) -> np.ndarray:
    """Each episode's last finite xy, [E, 2] (x, y are the maze state's first two dims)."""
    last = np.array([np.max(np.nonzero(np.isfinite(s[:, 0]))[0]) for s in states])
    return states[np.arange(len(states)), last, :2]


# The impassable cells of the zero-shot case: cells (4, 3) and (4, 4), between the start and the goal.
ZERO_SHOT_BOX = "box,x0=3.5,y0=2.5,x1=4.5,y1=4.5"
HYBRID_FIRE = "circle,cx=4,cy=4,r=0.6"

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("unintentional", "", description="none: the unguided plan distribution"),
        Scenario(
            "to-destination",
            "reach:x=5,y=5,at=any",
            target=(5.0, 5.0),
            description="distance to (5, 5) < 0.5 (the episode ends on arrival)",
        ),
        Scenario("stay-close", "speed:sign=1", description="none: compare path length with unintentional"),
        Scenario(
            "move-faraway",
            "speed:sign=-1",
            description="none: compare path length with unintentional",
        ),
        Scenario(
            "direction",
            "direction:dx=1,dy=-1,at=mean",
            description="the end at least 1 m to the right-bottom of the start, within 45 degrees",
        ),
        Scenario(
            "partial-x1",
            "partial:x=1,at=any",
            description="|x - 1| <= 0.3 (the episode ends on arrival)",
        ),
        Scenario(
            "partial-x5",
            "partial:x=5,at=any",
            description="|x - 5| <= 0.3 (the episode ends on arrival)",
        ),
        Scenario(
            "zero-shot",
            "reach:x=5,y=3,at=any",
            obstacles=(ZERO_SHOT_BOX,),
            target=(5.0, 3.0),
            description="distance to (5, 3), behind impassable cells, < 0.5 without touching them",
        ),
        Scenario(
            "hybrid",
            "reach:x=5,y=5,at=any",
            obstacles=(HYBRID_FIRE,),
            target=(5.0, 5.0),
            description="distance to (5, 5) < 0.5 without touching the fire at (4, 4)",
        ),
    )
}


def layout_scenarios(free_cells: list[tuple[int, int]], start: tuple[float, float]) -> dict[str, Scenario]:
    """The scenarios of a layout other than the open maze (whose nine are the paper's): the unguided
    distribution, and reaching the free cell farthest (by straight line) from the start."""
    far = max(free_cells, key=lambda c: (c[0] - start[0]) ** 2 + (c[1] - start[1]) ** 2)
    return {
        "unintentional": SCENARIOS["unintentional"],
        "to-destination": Scenario(
            "to-destination",
            f"reach:x={far[0]:g},y={far[1]:g},at=any",
            target=(float(far[0]), float(far[1])),
            description=f"reach the free cell farthest from the start, ({far[0]}, {far[1]})",
        ),
    }


def get_scenarios(name: str) -> list[Scenario]:
    """One scenario by name, or all of them for 'all'."""
    return pick_scenarios(SCENARIOS, name)
