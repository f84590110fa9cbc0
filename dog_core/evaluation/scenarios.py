"""The paper's maze scenarios (its maze figure), each a goal spec, solid obstacles and a success test.

All start from the centre of the open maze, (3, 3), with x and y both running 1..5 over the free
cells. "Right-bottom" is +x, -y as the figure draws it (x to the right, y up).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dog_core.errors import DogError

PAPER_START = (3.0, 3.0)
BASE_SCALE = 0.1
"""A sampler configuration's guidance scale is relative to this: with scale s, each scenario runs at
s * scenario.scale / BASE_SCALE (the bench's rows, the playground's presets)."""
SUCCESS_RADIUS = 0.5


@dataclass(frozen=True)
class Scenario:
    """A named goal with its physics obstacles and how success is judged."""

    name: str
    goal: str
    obstacles: tuple[str, ...] = ()
    target: tuple[float, float] | None = None
    """The point whose final distance < 0.5 counts as success, where there is one."""
    success: str = ""
    """One line saying what success means, for the JSON."""
    stop_on_success: bool = False
    """End an episode as soon as its success test holds (arrival), like D4RL's maze2d."""
    scale: float = 0.1
    """Guidance scale it is measured with unless `--scale` says otherwise. Goals that a plan can
    satisfy (reach a point, avoid a region) need only a nudge; goals with no optimum inside the
    data (go fast, go slow, go right-bottom) need a stronger push to move the distribution."""
    warm_start: bool = True
    """Whether it is measured with warm-started replans (`AgentConfig.warm_start`) unless
    `--warm-start`/`--no-warm-start` says otherwise. Off for move-faraway: a warm plan carries
    the last replan's push towards speed into the next, and plans pushed past the data's speeds
    are ones the executor cannot follow (path 0.83x unguided warm against 1.49x cold); and off
    for unintentional, the unguided baseline that move-faraway and stay-close are compared with."""
    lookahead: int = 0
    """Plan steps past the one due that the waypoint is taken from (`AgentConfig.lookahead`)
    unless `--lookahead` says otherwise. 1 for move-faraway: a waypoint further along a fast plan
    pushes the ball harder (path 1.54x unguided against 1.49x at 0, 50 episodes each); 0 for the
    rest, where it cut corners (zero-shot contact 9% at 1 against 2% at 0)."""

    def succeeded(self, final_xy: np.ndarray) -> np.ndarray | None:
        """Per-episode success from final positions [E, 2], or None where the scenario has no test."""
        test = _SUCCESS.get(self.name)
        return None if test is None else test(self, final_xy)


def _reached(s: Scenario, xy: np.ndarray) -> np.ndarray:
    return np.linalg.norm(xy - np.array(s.target), axis=1) < SUCCESS_RADIUS


_SUCCESS: dict[str, Callable[[Scenario, np.ndarray], np.ndarray]] = {
    "to-destination": _reached,
    "zero-shot": _reached,
    "hybrid": _reached,
    "partial-x1": lambda s, xy: np.abs(xy[:, 0] - 1.0) <= 0.3,
    "partial-x5": lambda s, xy: np.abs(xy[:, 0] - 5.0) <= 0.3,
    "direction": lambda s, xy: (xy[:, 0] > PAPER_START[0]) & (xy[:, 1] < PAPER_START[1]),
}

# The impassable cells of the zero-shot case: cells (4, 3) and (4, 4), between the start and the goal.
ZERO_SHOT_BOX = "box,x0=3.5,y0=2.5,x1=4.5,y1=4.5"
HYBRID_FIRE = "circle,cx=4,cy=4,r=0.6"

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("unintentional", "", success="none: the unguided plan distribution", warm_start=False),
        Scenario(
            "to-destination",
            "reach:x=5,y=5,at=any",
            target=(5.0, 5.0),
            success="distance to (5, 5) < 0.5 (the episode ends on arrival)",
            stop_on_success=True,
        ),
        Scenario("stay-close", "speed:sign=1", success="none: compare path length with unintentional", scale=0.3),
        Scenario(
            "move-faraway",
            "speed:sign=-1",
            success="none: compare path length with unintentional",
            scale=0.3,
            warm_start=False,
            lookahead=1,
        ),
        Scenario(
            "direction",
            "direction:dx=1,dy=-1,at=mean",
            success="final position in the right-bottom quadrant (x > 3, y < 3)",
            scale=0.3,
        ),
        Scenario(
            "partial-x1",
            "partial:x=1,at=any",
            success="|x - 1| <= 0.3 (the episode ends on arrival)",
            stop_on_success=True,
        ),
        Scenario(
            "partial-x5",
            "partial:x=5,at=any",
            success="|x - 5| <= 0.3 (the episode ends on arrival)",
            stop_on_success=True,
        ),
        Scenario(
            "zero-shot",
            f"reach:x=5,y=3,at=any ; avoid:{ZERO_SHOT_BOX},margin=0.25,w=20",
            obstacles=(ZERO_SHOT_BOX,),
            target=(5.0, 3.0),
            success="distance to (5, 3), behind impassable cells, < 0.5 without touching them",
            stop_on_success=True,
            scale=0.3,
        ),
        Scenario(
            "hybrid",
            f"reach:x=5,y=5,at=any ; avoid:{HYBRID_FIRE},margin=0.25,w=20",
            obstacles=(HYBRID_FIRE,),
            target=(5.0, 5.0),
            success="distance to (5, 5) < 0.5 without touching the fire at (4, 4)",
            stop_on_success=True,
        ),
    )
}


def get_scenarios(name: str) -> list[Scenario]:
    """One scenario by name, or all of them for 'all'."""
    if name == "all":
        return list(SCENARIOS.values())
    if name not in SCENARIOS:
        raise DogError(f"unknown scenario {name!r}; known: all, {', '.join(SCENARIOS)}")
    return [SCENARIOS[name]]
