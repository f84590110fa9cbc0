"""The hopper described for a language model: its dims and worked examples.

Why a module: the sheet is what the model knows of the hopper (`dog_core.language`), written
once beside the world's own constants (the fall line, the stay-up guard).
"""

from __future__ import annotations

from dog_core.worlds.base import DimInfo, LanguageSheet
from dog_core.worlds.locomotion.scenarios import STAY_UP_Z

GUARD = f"above:z={STAY_UP_Z:g},w=100"

TASK = (
    "A one-legged hopping robot (MuJoCo's Hopper) moves along a flat floor; the planner plans its "
    "next states. It falls, ending the episode, when its torso drops below z = 0.7 m or its pitch "
    "leaves -0.2..0.2 rad. Unguided it hops forward at about 1.5 m/s with the torso near 1.42 m. "
    f"Faster hopping is safer with the stay-up guard `{GUARD}`. There are no obstacles and no "
    "positions to reach: goals ask for speed, height or posture."
)

DIMS = (
    DimInfo("z", "torso height above the floor", "m", 0.7, 1.6),
    DimInfo("pitch", "torso pitch angle (positive leans back)", "rad", -0.2, 0.2),
    DimInfo("thigh", "thigh joint angle", "rad", -2.6, 0.0),
    DimInfo("leg", "knee (leg) joint angle", "rad", -2.6, 0.0),
    DimInfo("foot", "foot joint angle", "rad", -0.8, 0.8),
    DimInfo("vx", "forward speed of the torso", "m/s", -1.0, 4.0),
    DimInfo("vz", "vertical speed of the torso", "m/s", -4.0, 4.0),
    DimInfo("vpitch", "torso pitch rate", "rad/s", -10.0, 10.0),
    DimInfo("vthigh", "thigh joint velocity", "rad/s", -10.0, 10.0),
    DimInfo("vleg", "knee joint velocity", "rad/s", -10.0, 10.0),
    DimInfo("vfoot", "foot joint velocity", "rad/s", -10.0, 10.0),
)

EXAMPLES = (
    ("run faster but don't fall", f"maximize:vx ; {GUARD}", "push forward speed up, with the stay-up guard"),
    ("hop slowly", "minimize:vx", "pull forward speed down"),
    ("keep your torso low", "minimize:z", "pull torso height down"),
    ("hop at about 1 m/s", "expr:(mean(vx) - 1)**2", "keep the mean forward speed near 1 m/s"),
    ("stand tall and keep going", "maximize:z ; maximize:vx", "raise the torso, which this hopper does through speed"),
)


def hopper_sheet() -> LanguageSheet:
    return LanguageSheet(task=TASK, dims=DIMS, examples=EXAMPLES)
