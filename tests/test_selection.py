"""Which plan the agent follows: torn plans and plans through an excluded region are passed over,
and the world's default guidance schedule keeps guided plans followable where the flat one tears them."""

from dataclasses import replace

import numpy as np
import torch

from dog_core.goals import parse_goal
from dog_core.planning.guided import sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.selection import choose, torn, velocity_limits
from dog_core.planning.waypoints import position_velocity_pairs
from dog_core.worlds.registry import get_world

DIMS = ("x", "y", "vx", "vy")
PAIRS = ((0, 2), (1, 3))


def _line(n: int, step: float) -> torch.Tensor:
    plan = torch.zeros(1, n, 4, dtype=torch.float64)
    plan[0, :, 0] = 1.0 + step * torch.arange(n)
    plan[0, :, 1] = 3.0
    return plan


def test_a_jump_faster_than_the_data_moves_is_a_tear():
    vmax = np.array([5.0, 5.0])
    smooth, jumped = _line(20, 0.05), _line(20, 0.05)
    jumped[0, 10:, 0] += 1.5  # 1.5 m between steps 9 and 10: 15x what 5 m/s covers in 0.02 s
    assert not torn(smooth, PAIRS, 0.02, vmax)[0]
    assert torn(jumped, PAIRS, 0.02, vmax)[0]


def test_avoid_excludes_a_path_that_crosses_a_thin_wall_between_its_points():
    goal = parse_goal("reach:x=5,y=3,at=any ; avoid:box,x0=2.98,y0=2,x1=3.02,y1=4", DIMS)
    crossing = _line(20, 0.15)  # points at ...2.95, 3.10...: none inside the 4 cm wall
    wall = goal.terms[1]
    assert (wall.signed_distance(crossing[..., :2]) > 0).all()  # no point inside
    assert goal.excludes(crossing)[0]  # but the path between two of them crosses it
    clear = _line(20, 0.05)
    clear[0, :, 1] = 5.0  # the same line, 1 m above the wall's end
    assert not goal.excludes(clear)[0]
    assert not parse_goal("reach:x=5,y=3", DIMS).excludes(crossing)[0]  # reach excludes nothing


def test_choose_takes_the_lowest_energy_followable_plan_or_the_lowest_if_none_is():
    energy = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    valid = np.array([[True, True, True], [False, True, True]])
    followable = np.array([[False, False, True], [False, False, False]])
    assert choose(energy, valid, followable).tolist() == [2, 1]


def test_the_default_schedule_keeps_guided_plans_followable_where_flat_guidance_tears_them():
    world = get_world("maze2d-open")
    planner = DiffusionPlanner.load(world.scene.checkpoint_dir)
    starts = np.array([[1.2, 2.0, 0, 0], [3, 3, 1.0, 0.5], [1, 5, 0, 0], [3, 1, -1, 0]], np.float32)
    goal = parse_goal("reach:x=5,y=5,at=any", planner.state_dims)
    default = replace(world.sampler_defaults(), samples=16)
    assert default.guide_schedule != "flat"
    pairs, step_seconds = position_velocity_pairs(planner)
    vmax = velocity_limits(planner.normalizer, pairs)
    share = {}
    for name, settings in (("default", default), ("flat", replace(default, guide_schedule="flat", scale=0.1))):
        plan = sample_plans(planner, goal, starts, settings, seed=0)
        flat_plans = torch.from_numpy(plan.plans.reshape(-1, *plan.plans.shape[2:]))
        share[name] = float(torn(flat_plans, pairs, step_seconds, vmax).float().mean())
        assert np.array_equal(plan.followable.reshape(-1), ~torn(flat_plans, pairs, step_seconds, vmax).numpy())
        chosen_ok = plan.followable[np.arange(len(starts)), plan.chosen]
        assert (chosen_ok | ~plan.followable.any(axis=1)).all()  # a followable plan wherever there is one
    assert share["flat"] > 0.8  # the paper's flat step tears nearly every plan it pulls to a target
    assert share["default"] < 0.5, share
