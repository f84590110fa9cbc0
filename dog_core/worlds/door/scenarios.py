"""The door's scenarios (the paper's "Robot arm planning": keep the door closed, open it, open it
to an angle), each one goal on the same unconditional planner, run with the world's defaults.

Open asks for the hinge within 0.22 rad of its 1.57 rad stop at the end (so at least 1.35, D4RL's
success); keep closed keeps every planned hinge angle below 0.05 rad; open to an angle asks for
the hinge within 0.1 rad of the angle at the end (`partial:hinge=A,tol=0.1`, any A in 0-1.57 can
be typed). Door episodes run their whole 200 steps: the goals are states to reach and hold.
"""

from __future__ import annotations

from dog_core.worlds.base import Scenario
from dog_core.worlds.door.env import HINGE_MAX, OPEN_AT

CLOSED_BELOW = 0.05
"""rad: the hinge level keep-closed holds every plan step under (the target counts <= 0.1)."""
ANGLE_TOL = 0.1
"""rad: how near the asked angle open-to ends (and, in the metrics, holds over the last 20 steps)."""
ANGLES = (0.4, 0.8, 1.2)


def open_to(angle: float) -> str:
    """The goal spec of opening the door to `angle` rad."""
    return f"partial:hinge={angle:g},tol={ANGLE_TOL:g}"


DOOR_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("unguided", "", description="the planner's own distribution"),
        Scenario(
            "open",
            f"partial:hinge={HINGE_MAX:g},tol={HINGE_MAX - OPEN_AT:.2f}",
            description="open the door (hinge >= 1.35 rad at the end)",
        ),
        Scenario("keep-closed", f"below:hinge={CLOSED_BELOW:g}", description="keep the door closed"),
        *(
            Scenario(f"open-to-{a:g}", open_to(a), description=f"open the door to {a:g} rad and hold it")
            for a in ANGLES
        ),
    )
}
