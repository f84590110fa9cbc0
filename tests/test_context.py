"""Plans that continue the motion they are in: executed past states inpainted before the start
(`sample_plans(past=...)`, `AgentConfig.context`), on the door, whose state has no velocities."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dog_core.errors import DogError
from dog_core.goals import Goal
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent, fit_length, past_states
from dog_core.planning.guided import PlanRequest, SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.door.env import HINGE
from dog_core.worlds.registry import get_world

WORLD = get_world("door")
SETTINGS = SamplerSettings(samples=6, method="ddim", steps=5, scale=0.0)


@pytest.fixture(scope="module")
def planner() -> DiffusionPlanner:
    return DiffusionPlanner.load(WORLD.scene.checkpoint_dir)


def _scripted_opening(steps: int) -> np.ndarray:
    """States [steps + 1, D] of the scripted hand opening the door (the data's own behaviour)."""
    from dog_core.worlds.door.env import make_door_env
    from dog_core.worlds.door.expert import DoorExpert

    env = make_door_env()
    obs, _ = env.reset(seed=3)
    expert = DoorExpert(env.unwrapped)
    expert.reset(obs, np.random.default_rng(3), "open")
    out = [obs]
    for _ in range(steps):
        obs = env.step(expert.act(obs))[0]
        out.append(obs)
    return np.array(out, dtype=np.float32)


def test_past_states_are_one_plan_step_apart_and_only_those_lived():
    history = np.arange(2 * 11 * 1, dtype=np.float32).reshape(2, 11, 1)
    np.testing.assert_array_equal(past_states(history, 2, 4)[0, :, 0], [2.0, 6.0])  # steps 2, 6 before 10
    assert past_states(history, 8, 4).shape == (2, 2, 1)  # 10 steps lived: two plan steps of 4
    assert past_states(history[:, :3], 2, 4) is None
    plans = np.zeros((1, 2, 5, 3))
    plans[..., -1, :] = 7.0
    assert fit_length(plans, 3).shape == (1, 2, 3, 3)
    longer = fit_length(plans, 8)
    assert longer.shape == (1, 2, 8, 3) and (longer[..., 4:, :] == 7.0).all()


def test_a_plan_from_a_half_open_door_keeps_it_open_when_it_sees_the_past(planner):
    """From the state alone, the planner's plans shut a half-open door at once; with the steps that
    led there inpainted, they start where the door is."""
    states = _scripted_opening(160)
    t = int(np.argmax(states[:, HINGE] >= 0.5))
    assert 60 <= t <= 150, "the scripted hand opens the door past 0.5 rad"
    start = states[t][None]
    alone = sample_plans(planner, Goal([]), start, SETTINGS, seed=0).plans
    past = past_states(states[None, : t + 1], 16, planner.stride)
    with_past = sample_plans(planner, Goal([]), start, SETTINGS, seed=0, past=past).plans
    assert with_past.shape == (1, 6, planner.horizon - 16, planner.state_dim)
    np.testing.assert_allclose(with_past[:, :, 0], np.repeat(start[:, None], 6, axis=1), atol=1e-6)
    near = lambda p: np.abs(p[0, :, 1:4, HINGE] - start[0, HINGE]).mean()  # noqa: E731
    assert near(with_past) < 0.7 * near(alone), (near(with_past), near(alone))


def test_a_bad_past_is_refused_in_one_line(planner):
    start = np.zeros((1, planner.state_dim), np.float32)
    for bad in (np.zeros((1, 3, 5)), np.full((1, 2, planner.state_dim), np.nan), np.zeros((1, 31, planner.state_dim))):
        with pytest.raises(DogError, match="past states"):
            sample_plans(planner, Goal([]), start, SETTINGS, past=bad)
    a = PlanRequest(Goal([]), start, past=np.zeros((1, 2, planner.state_dim)))
    assert a.batch_key() != PlanRequest(Goal([]), start).batch_key()


def test_the_agent_replans_with_the_past_it_has_lived(planner):
    """Warm replans whose past grows (so the plans shorten) run through, and the plans in force
    hold the horizon less the past each replan saw."""
    executor = load_executor(WORLD.scene.checkpoint_dir)
    config = replace(WORLD.agent_defaults(), replan_every=4, max_steps=14, context=2)
    agent = Agent(planner, executor, Goal([]), SETTINGS, config)
    rollout = agent.run(WORLD.episodes(2, 0), seed=0, keep_plans=True)
    assert np.isfinite(rollout.states).all()
    lengths = [p.plans.shape[2] for p in rollout.plans]
    assert lengths == [planner.horizon, planner.horizon - 1, planner.horizon - 2, planner.horizon - 2]


def test_train_takes_the_known_prefix_and_refuses_one_past_the_plan():
    from dog_core.cli import parse
    from dog_core.commands.train import configs

    _, _, planner_cfg, _, _ = configs(parse(["train", "--scene", "door", "--out", "x", "--known-prefix", "16"]))
    assert planner_cfg.diffusion.known_prefix == 16
    assert configs(parse(["train", "--scene", "door", "--out", "x"]))[2].diffusion.known_prefix == 0
    with pytest.raises(DogError, match="--known-prefix must be in 0..30"):
        configs(parse(["train", "--scene", "door", "--out", "x", "--known-prefix", "31"]))


def test_a_context_longer_than_the_plan_is_refused_before_anything_runs(planner):
    config = replace(WORLD.agent_defaults(), context=planner.horizon - 1)
    with pytest.raises(DogError, match=f"at most {planner.horizon - 2}"):
        Agent(planner, None, Goal([]), SETTINGS, config)
