"""Guided sampling steers the shipped planners (the default and the playground's fast one); non-finite
goals are contained; the agent closes the loop.

Statistical claims use fixed seeds and margins that a flipped sign or a broken scale would miss.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pytest
import torch

from dog_core.errors import DogError
from dog_core.goals import Goal, parse_goal
from dog_core.goals.terms import GoalTerm
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent, AgentConfig
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.waypoints import position_velocity_pairs, with_path_velocities
from dog_core.worlds.maze import PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from dog_core.worlds.registry import get_scene, get_world

SCENE = get_scene("maze2d-open")
WORLD = get_world("maze2d-open")
FAST = SamplerSettings(samples=48, method="ddim", steps=15, scale=0.1)
CENTRE = np.array([3.0, 3.0])


@pytest.fixture(scope="module", params=["default", "fast"])
def planner(request) -> DiffusionPlanner:
    return DiffusionPlanner.load(
        SCENE.checkpoint_dir if request.param == "default" else SCENE.playground_checkpoint_dir
    )


def ends(plan):
    return plan.plans[0, :, -1, :2]


def test_reach_guidance_beats_unguided(planner):
    goal = parse_goal("reach:x=5,y=5", planner.state_dims)
    guided = sample_plans(planner, goal, CENTRE, FAST, seed=0)
    unguided = sample_plans(planner, goal, CENTRE, FAST.__class__(**{**FAST.__dict__, "scale": 0.0}), seed=0)
    d_g = np.linalg.norm(ends(guided) - 5.0, axis=1)
    d_u = np.linalg.norm(ends(unguided) - 5.0, axis=1)
    assert d_g.mean() < 0.4 * d_u.mean(), (d_g.mean(), d_u.mean())
    # Open loop at scale 0.1 the default planner puts 0.875 of its plans within 0.5 of the target, the
    # fast one 0.75 (its few misses stop short; closed loop it reaches as often: test_fast_replanning).
    assert (d_g < 0.5).mean() >= (0.8 if planner.meta["unet"]["dim_mults"] == [1, 2, 4] else 0.7)
    # Energies are reported per term and the chosen plan has the lowest total of the followable ones.
    pool = guided.followable[0] if guided.followable[0].any() else np.ones_like(guided.followable[0])
    assert set(guided.terms) == {"reach"} and guided.chosen[0] == np.argmin(np.where(pool, guided.energy[0], np.inf))


def test_partial_goal_fixes_x_and_leaves_y_free(planner):
    goal = parse_goal("partial:x=1", planner.state_dims)
    guided = sample_plans(planner, goal, CENTRE, FAST, seed=1)
    unguided = sample_plans(planner, Goal([]), CENTRE, FAST, seed=1)
    assert np.abs(ends(guided)[:, 0] - 1).mean() < 0.6 * np.abs(ends(unguided)[:, 0] - 1).mean()
    assert ends(guided)[:, 1].std() >= 0.4 * ends(unguided)[:, 1].std()


def test_avoid_keeps_plans_out_of_a_region_in_their_way(planner):
    dims = planner.state_dims
    reach = parse_goal("reach:x=5,y=5", dims)
    both = parse_goal("reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.6,w=5", dims)
    inside = lambda p: (np.linalg.norm(p.plans[0, :, :, :2] - 4.0, axis=-1) < 0.6).mean()  # noqa: E731
    a, b = sample_plans(planner, reach, CENTRE, FAST, seed=2), sample_plans(planner, both, CENTRE, FAST, seed=2)
    assert inside(a) > 0.02  # the straight way goes through the circle...
    assert inside(b) < 0.3 * inside(a)  # ...and the avoid term bends the fan around it


@pytest.mark.parametrize(
    "variant",
    [
        {"grad_norm": "raw", "scale": 0.5},
        {"grad_norm": "clip", "clip": 0.1, "scale": 1.0},
        {"through_model": False, "scale": 0.1},
        {"guide_fraction": 0.5, "scale": 0.15},
        {"guide_iters": 2, "scale": 0.06},
        {"method": "ddpm", "steps": None, "scale": 0.03},
    ],
)
def test_every_guidance_option_steers(planner, variant):
    goal = parse_goal("direction:dx=1,dy=-1", planner.state_dims)
    settings = SamplerSettings(**{**FAST.__dict__, **variant, "samples": 16})  # margins ~2.7-3.4 m at 16 and 32
    guided = sample_plans(planner, goal, CENTRE, settings, seed=3)
    unguided = sample_plans(planner, goal, CENTRE, SamplerSettings(**{**settings.__dict__, "scale": 0.0}), seed=3)
    progress = lambda p: (ends(p) - CENTRE) @ np.array([1, -1]) / np.sqrt(2)  # noqa: E731
    assert progress(guided).mean() > progress(unguided).mean() + 0.5, variant


@dataclass
class HalfNaN(GoalTerm):
    """A goal that is NaN for every other plan (or all of them)."""

    kind: ClassVar[str] = "halfnan"
    everywhere: bool = False

    def energy(self, traj, history=None):
        e = traj[:, -1, 0] * 1.0
        mask = torch.ones_like(e, dtype=torch.bool) if self.everywhere else (torch.arange(len(e)) % 2 == 0)
        return torch.where(mask, torch.full_like(e, float("nan")), e)

    def params_spec(self) -> str:
        return ""


def test_non_finite_energies_are_dropped_not_propagated(planner):
    goal = Goal([HalfNaN(dims=planner.state_dims)])
    plan = sample_plans(planner, goal, CENTRE, SamplerSettings(samples=8, method="ddim", steps=5, scale=0.1), seed=0)
    assert np.isfinite(plan.plans).all()
    assert list(plan.valid[0]) == [False, True] * 4 and plan.chosen[0] % 2 == 1
    with pytest.raises(DogError, match="not finite for any plan"):
        sample_plans(
            planner,
            Goal([HalfNaN(dims=planner.state_dims, everywhere=True)]),
            CENTRE,
            SamplerSettings(samples=4, method="ddim", steps=3),
            seed=0,
        )


def test_agent_reaches_a_target_and_accepts_a_new_goal(planner):
    """With the world's own sampler and agent settings (16 plans): what a user's goal gets. (At half
    the world's scale, 0.1, the closed loop missed (5, 5) from all three starts with one torch
    thread and reached it with two: too weak a pull to hold from the float noise.)"""
    env = PointMazeEnv("open")
    executor = load_executor(SCENE.checkpoint_dir)
    settings = replace(WORLD.sampler_defaults(), samples=16)
    agent = Agent(
        planner,
        executor,
        parse_goal("reach:x=5,y=5,at=any", planner.state_dims),
        settings,
        replace(WORLD.agent_defaults(), max_steps=300),
    )
    near = lambda target: lambda s: np.linalg.norm(s[:, :2] - np.array(target), axis=1) < 0.5  # noqa: E731
    out = agent.run(MazeEpisodes(env, np.array([[3.0, 3.0], [1.0, 1.0], [2.0, 4.0]])), seed=0, done_fn=near((5.0, 5.0)))
    assert (out.done_step < 300).all(), out.done_step  # every episode arrived (a corner-to-corner run is 5.7 m)
    assert out.states.shape == (3, 301, 4) and np.isnan(out.states[:, -1]).all()  # NaN after arrival
    # A new goal is taken at once: the next run heads for it.
    agent.set_goal(parse_goal("reach:x=1,y=5,at=any", planner.state_dims))
    out2 = agent.run(MazeEpisodes(env, np.array([[5.0, 5.0]])), seed=1, done_fn=near((1.0, 5.0)))
    assert out2.done_step[0] < 300


def test_waypoint_velocities_follow_the_plans_path(planner):
    """A plan whose positions move at 2 m/s in x while its velocity channels say 0 (what strong
    guidance leaves behind): blended waypoints take the velocity its positions imply."""
    pairs, step_s = position_velocity_pairs(planner)
    assert pairs == ((0, 2), (1, 3)) and step_s == pytest.approx(planner.stride * 0.01)
    h = planner.horizon
    plan = np.zeros((3, h, 4), np.float32)
    plan[:, :, 0] = 1.0 + 2.0 * step_s * np.arange(h)
    plan[:, :, 1] = 3.0
    plan[:, 0, 2:] = (0.3, -0.1)  # the measured start keeps its own velocity
    full = with_path_velocities(plan, pairs, step_s, 1.0)
    np.testing.assert_allclose(full[:, 1:, 2], 2.0, rtol=1e-4)
    np.testing.assert_allclose(full[:, 1:, 3], 0.0, atol=1e-4)
    np.testing.assert_array_equal(full[:, 0], plan[:, 0])
    np.testing.assert_array_equal(full[..., :2], plan[..., :2])  # positions never move
    np.testing.assert_allclose(with_path_velocities(plan, pairs, step_s, 0.5)[:, 1:, 2], 1.0, rtol=1e-4)
    assert with_path_velocities(plan, pairs, step_s, 0.0) is plan
    consistent = full.copy()  # a plan that already agrees with itself is left as it is
    np.testing.assert_allclose(with_path_velocities(consistent, pairs, step_s, 0.7), consistent, atol=1e-5)
    with pytest.raises(DogError, match="path_velocity"):
        AgentConfig(path_velocity=1.5)


def test_a_trace_records_each_reverse_step_and_changes_nothing(planner):
    """The playground's denoising scrubber reads `trace`: the noise first, then x_t after every
    reverse step, the last being exactly the plans returned; without a list nothing is recorded
    and the plans are the same."""
    goal = parse_goal("reach:x=5,y=5", planner.state_dims)
    settings = SamplerSettings(samples=4, method="ddim", steps=5, scale=0.2)
    trace: list[np.ndarray] = []
    traced = sample_plans(planner, goal, CENTRE, settings, seed=3, trace=trace)
    plain = sample_plans(planner, goal, CENTRE, settings, seed=3)
    assert len(trace) == 5 + 1 and all(t.shape == traced.plans.shape for t in trace)
    np.testing.assert_array_equal(trace[-1], traced.plans)
    np.testing.assert_array_equal(plain.plans, traced.plans)  # off (None): the same plans
    spread = [float(np.linalg.norm(t[0, :, -1, :2] - traced.plans[0, :, -1, :2], axis=-1).mean()) for t in trace]
    assert spread[0] > 0.3 and spread[-1] == 0.0  # from noise to the plans
    warm: list[np.ndarray] = []
    sample_plans(planner, goal, CENTRE, settings, seed=3, init=traced.plans, trace=warm)
    assert 1 < len(warm) < len(trace)  # a warm start runs (and records) only the steps below its level


def test_small_batches_run_on_aten_kernels_and_plan_the_same(monkeypatch):
    """The playground's 8 plans on the fast planner run on ATen's convolutions (faster there than
    oneDNN's, docs/benchmarks.md); the plans equal oneDNN's up to float round-off, torch's switch
    is restored after, and a large batch keeps oneDNN."""
    import dog_core.models.conv_kernels as kernels

    planner = DiffusionPlanner.load(SCENE.playground_checkpoint_dir)
    seen: list[bool] = []
    forward = planner.model.forward

    def spy(*args, **kwargs):
        seen.append(torch.backends.mkldnn.enabled)
        return forward(*args, **kwargs)

    monkeypatch.setattr(planner.model, "forward", spy)
    goal, settings = parse_goal("reach:x=5,y=5", planner.state_dims), replace(FAST, samples=8, steps=5)
    aten = sample_plans(planner, goal, CENTRE, settings, seed=3)
    assert seen and not any(seen) and torch.backends.mkldnn.enabled
    seen.clear()
    monkeypatch.setattr(kernels, "SMALL_WORK", 0)
    onednn = sample_plans(planner, goal, CENTRE, settings, seed=3)
    assert seen and all(seen)
    np.testing.assert_allclose(aten.plans, onednn.plans, atol=1e-3)
    seen.clear()
    monkeypatch.setattr(kernels, "SMALL_WORK", 256)
    sample_plans(planner, goal, CENTRE, replace(settings, samples=64), seed=3)
    assert seen and all(seen)
