"""The door described for a language model: its 39 dims and worked examples (`dog_core.language`)."""

from __future__ import annotations

from dog_core.worlds.base import DimInfo, LanguageSheet
from dog_core.worlds.door.env import HINGE_MAX, OPEN_AT, STATE_DIMS, make_door_env
from dog_core.worlds.door.scenarios import CLOSED_BELOW, open_to

TASK = (
    "A 24-joint robot hand on a 4-joint arm (Adroit, MuJoCo) faces a door with a lever handle. The "
    "door is closed at the start; to open it the hand must turn the handle (the latch) past about "
    "1.25 rad and pull. The hinge angle goes from 0 (closed) to 1.57 rad (wide open); the door "
    f"counts as open at {OPEN_AT:g} rad. Each episode is 200 steps (2 s). There are no obstacles: "
    "goals ask for door angles, the latch, or where the palm goes."
)

_FINGERS = {"ff": "first finger", "mf": "middle finger", "rf": "ring finger", "lf": "little finger", "th": "thumb"}
_ARM = {
    "arrx": "forearm pitch (about world -x; + tilts the hand down)",
    "arry": "forearm yaw (about world +z)",
    "arrz": "forearm roll about its own axis (world +y, towards the door)",
    "wrj1": "wrist side-to-side (about world +z at rest)",
    "wrj0": "wrist flexion (about world -x at rest)",
}
_POINTS = {"palm": "the palm", "handle": "the door handle", "gap": "the palm minus the handle"}


def _dim(name: str, ranges: dict[str, tuple[float, float]]) -> DimInfo:
    if name in _ARM:
        return DimInfo(name, _ARM[name], "rad", *ranges[name])
    if name[:2] in _FINGERS and name[2] == "j":
        return DimInfo(
            name, f"{_FINGERS[name[:2]]} joint {name[3:]} angle (4/3: spread, 2-0: flexion)", "rad", *ranges[name]
        )
    if name == "latch":
        return DimInfo(name, "handle (latch) angle; the door unlocks past about 1.25", "rad", 0.0, 1.8)
    if name == "hinge":
        return DimInfo(name, "door hinge angle: 0 closed, 1.57 wide open", "rad", 0.0, HINGE_MAX)
    if name == "open_flag":
        return DimInfo(name, "+1 once the hinge passes 1.0 rad, else -1", "", -1.0, 1.0)
    point, axis = name.rsplit("_", 1)
    span = (-0.5, 0.5) if point == "gap" else (-0.5, 0.6)
    return DimInfo(name, f"{axis} of {_POINTS[point]} (x right, y towards the door, z up)", "m", *span)


EXAMPLES = (
    ("open the door", f"partial:hinge={HINGE_MAX:g},tol={HINGE_MAX - OPEN_AT:.2f}", "hinge to its wide-open stop"),
    ("keep the door shut", f"below:hinge={CLOSED_BELOW:g}", "keep every planned hinge angle under 0.05 rad"),
    ("open it about half way", open_to(0.8), "hinge to 0.8 rad at the end"),
    ("open the door as wide as you can", "maximize:hinge", "push the hinge angle up"),
    (
        "turn the handle but leave the door closed",
        "partial:latch=1.4 ; below:hinge=0.05",
        "latch turned, hinge kept near 0",
    ),
)


def door_sheet() -> LanguageSheet:
    """The sheet, with each joint's range read from the env's model."""
    model = make_door_env().unwrapped.model
    ranges = {model.joint(j).name.lower(): tuple(float(v) for v in model.jnt_range[j]) for j in range(model.njnt)}
    return LanguageSheet(task=TASK, dims=tuple(_dim(n, ranges) for n in STATE_DIMS), examples=EXAMPLES)
