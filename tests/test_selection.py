"""Which plan the agent follows: torn plans and plans through an excluded region are passed over,
and the world's default guidance schedule keeps guided plans followable where the flat one tears them."""

from dataclasses import replace

import numpy as np
import pytest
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


def test_episodes_with_no_followable_plan_are_sampled_once_more():
    """`retry_unfollowable`: only the stuck episodes are sampled again (cold, other noise, their own
    goals and states), and their plans replaced only where the retry has a followable one."""
    from dog_core.goals.batch import GoalBatch
    from dog_core.goals.goal import Goal
    from dog_core.planning.agent import Agent, AgentConfig
    from dog_core.planning.guided import Plan, SamplerSettings
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.worlds.registry import get_scene

    planner = DiffusionPlanner.load(get_scene("maze2d-open").playground_checkpoint_dir)
    calls = []

    def fake_sampler(planner, goal, states, settings, seed=0, history=None, init=None):
        calls.append((goal, states.copy(), seed, init))
        e, n = len(states), settings.samples
        first = len(calls) == 1
        followable = np.ones((e, n), bool)
        if first:  # episodes 1 and 2 stuck
            followable[1:3] = False
        else:  # the retry helps the first of them only
            followable[1:] = False
        return Plan(
            plans=np.full((e, n, planner.horizon, 4), float(len(calls)), np.float32),
            energy=np.full((e, n), float(len(calls))),
            terms={"reach": np.full((e, n), float(len(calls)))},
            valid=np.ones((e, n), bool),
            chosen=np.zeros(e, int),
            seconds=0.1,
            followable=followable,
        )

    goals = GoalBatch([Goal([]) for _ in range(4)])
    agent = Agent(planner, None, goals, SamplerSettings(samples=3), AgentConfig(retry_unfollowable=True))
    agent.sampler = fake_sampler
    states = np.arange(16, dtype=np.float32).reshape(4, 4)
    plan = agent.plan(states, 0, seed=5)
    assert len(calls) == 2
    goal, again_states, again_seed, again_init = calls[1]
    np.testing.assert_array_equal(again_states, states[1:3])
    assert isinstance(goal, GoalBatch) and goal.goals == goals.goals[1:3]
    assert again_seed != 5 and again_init is None
    assert plan.plans[1].max() == 2 and plan.followable[1].all()  # replaced by the retry
    assert plan.plans[2].max() == 1 and plan.plans[0].max() == 1  # not helped, not stuck: kept
    assert plan.terms["reach"][1, 0] == 2 and plan.seconds == pytest.approx(0.2)
    calls.clear()
    off = Agent(planner, None, goals, SamplerSettings(samples=3), AgentConfig())
    off.sampler = fake_sampler
    off.plan(states, 0, seed=5)
    assert len(calls) == 1  # off by default: one call
