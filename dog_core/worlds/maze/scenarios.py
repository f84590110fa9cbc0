"""The paper's maze scenarios (its maze figure), each a goal spec, solid obstacles and a success test.

Each scenario carries the agent settings it was measured with (`Scenario.agent`): warm-started
replans for all but move-faraway and the unguided baseline, whose warm plans carry each replan's
push towards speed into the next (path 0.83x unguided warm against 1.49x cold); lookahead 1 for
move-faraway, whose faster plans push the ball harder that way, 0 for the rest, where it cut
corners (docs/maze.md).

All start from the centre of the open maze, (3, 3), with x and y both running 1..5 over the free
cells. "Right-bottom" is +x, -y as the figure draws it (x to the right, y up).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dog_core.worlds.base import Scenario, pick_scenarios

PAPER_START = (3.0, 3.0)
BASE_SCALE = 0.1
"""A sampler configuration's guidance scale is relative to this: with scale s, each scenario runs at
s * scenario.scale / BASE_SCALE (the bench's rows, the playground's presets)."""
SUCCESS_RADIUS = 0.5


def final_positions(states: np.ndarray) -> np.ndarray:
    """Each episode's last finite xy, [E, 2] (x, y are the maze state's first two dims)."""
    last = np.array([np.max(np.nonzero(np.isfinite(s[:, 0]))[0]) for s in states])
    return states[np.arange(len(states)), last, :2]


def reached(x: float, y: float) -> Callable[[np.ndarray], np.ndarray]:
    """Success: the final position within `SUCCESS_RADIUS` of (x, y)."""
    return lambda states: np.linalg.norm(final_positions(states) - np.array([x, y]), axis=-1) < SUCCESS_RADIUS


def x_within(x: float, tol: float = 0.3) -> Callable[[np.ndarray], np.ndarray]:
    """Success: the final x within `tol` of `x`."""
    return lambda states: np.abs(final_positions(states)[:, 0] - x) <= tol


def right_bottom_of(x: float, y: float) -> Callable[[np.ndarray], np.ndarray]:
    """Success: the final position right of and below (x, y)."""

    def test(states: np.ndarray) -> np.ndarray:
        xy = final_positions(states)
        return (xy[:, 0] > x) & (xy[:, 1] < y)

    return test


# The impassable cells of the zero-shot case: cells (4, 3) and (4, 4), between the start and the goal.
ZERO_SHOT_BOX = "box,x0=3.5,y0=2.5,x1=4.5,y1=4.5"
HYBRID_FIRE = "circle,cx=4,cy=4,r=0.6"

COLD = {"warm_start": False}
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("unintentional", "", description="none: the unguided plan distribution", agent=COLD),
        Scenario(
            "to-destination",
            "reach:x=5,y=5,at=any",
            target=(5.0, 5.0),
            description="distance to (5, 5) < 0.5 (the episode ends on arrival)",
            success=reached(5.0, 5.0),
            stop_on_success=True,
        ),
        Scenario("stay-close", "speed:sign=1", description="none: compare path length with unintentional", scale=0.3),
        Scenario(
            "move-faraway",
            "speed:sign=-1",
            description="none: compare path length with unintentional",
            scale=0.3,
            agent={"warm_start": False, "lookahead": 1},
        ),
        Scenario(
            "direction",
            "direction:dx=1,dy=-1,at=mean",
            description="final position in the right-bottom quadrant (x > 3, y < 3)",
            success=right_bottom_of(*PAPER_START),
            scale=0.3,
        ),
        Scenario(
            "partial-x1",
            "partial:x=1,at=any",
            description="|x - 1| <= 0.3 (the episode ends on arrival)",
            success=x_within(1.0),
            stop_on_success=True,
        ),
        Scenario(
            "partial-x5",
            "partial:x=5,at=any",
            description="|x - 5| <= 0.3 (the episode ends on arrival)",
            success=x_within(5.0),
            stop_on_success=True,
        ),
        Scenario(
            "zero-shot",
            f"reach:x=5,y=3,at=any ; avoid:{ZERO_SHOT_BOX},margin=0.25,w=20",
            obstacles=(ZERO_SHOT_BOX,),
            target=(5.0, 3.0),
            description="distance to (5, 3), behind impassable cells, < 0.5 without touching them",
            success=reached(5.0, 3.0),
            stop_on_success=True,
            scale=0.3,
        ),
        Scenario(
            "hybrid",
            f"reach:x=5,y=5,at=any ; avoid:{HYBRID_FIRE},margin=0.25,w=20",
            obstacles=(HYBRID_FIRE,),
            target=(5.0, 5.0),
            description="distance to (5, 5) < 0.5 without touching the fire at (4, 4)",
            success=reached(5.0, 5.0),
            stop_on_success=True,
        ),
    )
}


def get_scenarios(name: str) -> list[Scenario]:
    """One scenario by name, or all of them for 'all'."""
    return pick_scenarios(SCENARIOS, name)
