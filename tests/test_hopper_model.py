"""The hopper's model half: its episodes step like gymnasium's, the agent ends episodes on a fall,
the shipped planner moves its plans in the direction each goal asks, the BC baseline hops, and
the closed loop keeps the hopper up, and the CLI refuses bad hopper input in one line."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from cli_runner import run_dog

from dog_core.errors import DogError
from dog_core.evaluation.evaluate import evaluate_scenario, scenario_agent_config
from dog_core.goals import parse_goal
from dog_core.models.bc import load_bc
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent, AgentConfig
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import Scenario
from dog_core.worlds.locomotion.ars import LinearPolicy
from dog_core.worlds.locomotion.datasets import DEFAULT_POLICY_DIR
from dog_core.worlds.locomotion.episodes import HopperEpisodes
from dog_core.worlds.locomotion.metrics import D4RL_HOPPER_EXPERT, D4RL_HOPPER_RANDOM, normalized_return
from dog_core.worlds.locomotion.rewards import LEVEL_CHECKPOINTS, REWARD_GOAL, run_policy
from dog_core.worlds.locomotion.rollouts import EpisodeRunner
from dog_core.worlds.locomotion.scenarios import HOPPER_SCENARIOS
from dog_core.worlds.registry import ASSETS, get_world

WORLD = get_world("hopper")
SCENE = WORLD.scene


@pytest.fixture(scope="module")
def planner() -> DiffusionPlanner:
    return DiffusionPlanner.load(SCENE.checkpoint_dir)


@pytest.fixture(scope="module")
def executor():
    return load_executor(SCENE.checkpoint_dir)


def test_hopper_episodes_step_exactly_like_gymnasium():
    env, ref = gym.make("Hopper-v5"), gym.make("Hopper-v5")
    world = HopperEpisodes(env, [5, 6])
    obs, _ = ref.reset(seed=6)
    np.testing.assert_array_equal(world.observe()[1], obs.astype(np.float32))
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, 3)
        o, r, term, _, _ = ref.step(a)
        r_w, term_w = world.step(1, a)
        np.testing.assert_array_equal(world.observe()[1], o.astype(np.float32))
        assert r_w == pytest.approx(r, abs=1e-12) and term_w == term
        if term:
            break
    assert term, "random torques should make the hopper fall within 200 steps"


def test_normalized_return_uses_d4rl_references():
    np.testing.assert_allclose(normalized_return([D4RL_HOPPER_RANDOM, D4RL_HOPPER_EXPERT]), [0.0, 100.0])


def test_shipped_hopper_checkpoint_is_small_and_names_its_dims(planner):
    models = {"planner.safetensors", "planner.json", "executor.safetensors", "executor.json"}
    reward_table = models | {"bc.safetensors", "bc.json"}
    dirs = {SCENE.checkpoint_dir: models} | {
        ASSETS / "checkpoints" / d: reward_table for d in LEVEL_CHECKPOINTS.values()
    }
    for directory, files in dirs.items():
        for path in directory.iterdir():
            assert path.stat().st_size < 10 * 1024 * 1024, path
        assert {p.name for p in directory.iterdir()} >= files, directory
    assert planner.state_dims == SCENE.state_dims
    assert planner.meta["dataset_id"] == "dog/hopper-speeds-v0"
    assert planner.meta["dt"] == pytest.approx(0.008) and planner.stride == 1


def test_agent_ends_an_episode_when_the_hopper_falls(planner):
    class Flail:  # full torque one way: the hopper topples within a second
        def act(self, state, waypoint):
            return torch.tensor([[1.0, -1.0, 1.0]]).repeat(len(state), 1)

    settings = SamplerSettings(samples=2, method="ddim", steps=2, scale=0.0)
    agent = Agent(
        planner, Flail(), parse_goal("", SCENE.state_dims), settings, AgentConfig(max_steps=300, warm_start=False)
    )
    out = agent.run(HopperEpisodes(gym.make("Hopper-v5"), [0, 1]))
    assert out.terminated.all() and (out.done_step < 300).all()
    for e, n in enumerate(out.done_step):
        assert np.isfinite(out.states[e, n]).all() and np.isnan(out.states[e, n + 1 :]).all()
        assert out.rewards[e, n:].sum() == 0.0


def test_the_executor_is_handed_held_dims_at_the_states_value(planner):
    seen = []

    class Spy:  # records what the agent hands the executor; stands still
        def act(self, state, waypoint):
            seen.append((state.numpy().copy(), waypoint.numpy().copy()))
            return torch.zeros(len(state), 3)

    vx = SCENE.dim_index("vx")
    base = AgentConfig(max_steps=6, warm_start=False)
    recipe = scenario_agent_config(FASTER_RECIPE, base, SCENE.state_dims, set())  # a scenario's own, as an option
    assert (recipe.held_dims, recipe.replan_every) == ((vx,), 2)
    assert scenario_agent_config(HOPPER_SCENARIOS["faster"], base, SCENE.state_dims, set()) == base  # none shipped
    settings = SamplerSettings(samples=2, method="ddim", steps=2, scale=0.1)
    goal = parse_goal("maximize:vx", SCENE.state_dims)
    for held in ((), (vx,)):
        seen.clear()
        cfg = AgentConfig(max_steps=6, replan_every=2, warm_start=False, held_dims=held)
        Agent(planner, Spy(), goal, settings, cfg).run(HopperEpisodes(gym.make("Hopper-v5"), [0, 1]))
        states = np.stack([s for s, _ in seen])
        waypoints = np.stack([w for _, w in seen])
        assert len(seen) == 6
        others = [d for d in range(SCENE.state_dim) if d != vx]
        assert np.abs(waypoints[..., others] - states[..., others]).max() > 1e-3  # the plan's, not the state
        if held:
            assert np.array_equal(waypoints[..., vx], states[..., vx])
        else:  # guided towards speed, the plan's vx 4 steps ahead is not the standing start's
            assert np.abs(waypoints[..., vx] - states[..., vx]).min() > 1e-3
    with pytest.raises(DogError, match="held_dims"):
        Agent(planner, Spy(), goal, settings, AgentConfig(held_dims=(SCENE.state_dim,)))


def _mid_gait_state() -> np.ndarray:
    """Where the shipped expert policy is after 150 steps, hopping at full speed."""
    policy, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "expert")
    return EpisodeRunner("Hopper-v5", 150).run(*policy.affine(), seed=0).observations[-1:].astype(np.float32)


def _plan_means(planner, spec: str, dim: str) -> float:
    start = _mid_gait_state()
    settings = SamplerSettings(samples=32, method="ddim", steps=10, scale=0.1 if spec else 0.0)
    plan = sample_plans(planner, parse_goal(spec, SCENE.state_dims), start, settings, seed=0)
    return float(plan.plans[0, :, :, SCENE.dim_index(dim)].mean())


def test_guided_plans_move_speed_and_height_the_way_the_goal_asks(planner):
    # Measured from the expert's state after 150 steps (32 plans, DDIM 10, scale 0.1; the
    # 16,000-step planner): planned vx unguided 2.33 m/s, maximize 2.47, minimize 2.20; planned z
    # maximize 1.454 m, minimize 1.393. (In closed loop maximize:z moves the executed height the
    # other way: README.)
    vx0 = _plan_means(planner, "", "vx")
    fast, slow = _plan_means(planner, "maximize:vx", "vx"), _plan_means(planner, "minimize:vx", "vx")
    assert fast > vx0 + 0.1 and slow < vx0 - 0.08 and fast > slow + 0.2, (vx0, fast, slow)
    high, low = _plan_means(planner, "maximize:z", "z"), _plan_means(planner, "minimize:z", "z")
    assert high > low + 0.03, (high, low)


def _closed_loop(planner, executor, scenario: str | Scenario, episodes: int, max_steps: int, samples: int = 4) -> dict:
    sc = HOPPER_SCENARIOS[scenario] if isinstance(scenario, str) else scenario
    settings = sc.sampler(replace(WORLD.sampler_defaults(), samples=samples))
    base = replace(WORLD.agent_defaults(), max_steps=max_steps)
    cfg = scenario_agent_config(sc, base, SCENE.state_dims, set())  # the scenario's replan interval and held dims
    return evaluate_scenario(WORLD, planner, executor, sc, episodes, settings, cfg).metrics


@pytest.fixture(scope="module")
def unguided(planner, executor) -> dict:
    return _closed_loop(planner, executor, "unguided", 3, 450)


FASTER_RECIPE = replace(HOPPER_SCENARIOS["faster"], agent={"replan_every": 2, "held_dims": ("vx",)})
"""Faster with the settings it measured 1.97 m/s with (docs/hopper.md): an option a scenario may
carry; the shipped scenarios carry none."""


@pytest.fixture(scope="module")
def faster(planner, executor) -> dict:
    return _closed_loop(planner, executor, FASTER_RECIPE, 3, 450)


def test_closed_loop_keeps_the_hopper_up(unguided):
    # The shipped planner + T_a = 4 executor, handed the plan state 4 steps ahead (the scene's
    # lookahead): with the T_a = 1 executor and the next plan state, every episode fell by ~200
    # steps; the medium-expert model, like its medium half, fell in every episode after ~300-440.
    assert unguided["fall_rate"] == 0.0 and unguided["speed_mean"] > 0.5, unguided


def test_faster_runs_faster_than_unguided_and_stands(unguided, faster):
    # Faster replanning every 2 steps with vx held (the recipe's settings). Measured here (3 x 450
    # steps, 4 plans, the standing start's ramp included): 1.75 m/s against 1.50, none falling.
    # Over 20 x 1000 steps (README): 1.97 m/s against 1.58, none falling.
    assert faster["fall_rate"] == 0.0, faster["per_episode"]["steps"]
    assert faster["speed_mean"] > 1.12 * unguided["speed_mean"], (faster["speed_mean"], unguided["speed_mean"])


def test_faster_runs_faster_than_slower_in_closed_loop(planner, executor, faster):
    slow = _closed_loop(planner, executor, replace(HOPPER_SCENARIOS["slower"], scale=0.4), 2, 300)
    assert faster["speed_mean"] > slow["speed_mean"] + 0.3, (faster["speed_mean"], slow["speed_mean"])


def test_reward_goal_stands_longer_than_speed_alone_on_medium_replay():
    # Measured with `rewards` (8 plans): asked for speed alone (10 episodes, scale 0.04) the
    # medium-replay model runs a crouch (z ~1.1 m) that collapses after ~138 steps; with the
    # stay-tall guard (20 episodes, scale 0.1) it falls after ~436 (BC: ~216). Here both at scale
    # 0.1, 6 x 300 steps: alone 129-139 steps, mean z 1.06 m; guarded 300 in 5 of 6 (one fell at 69).
    directory = ASSETS / "checkpoints" / LEVEL_CHECKPOINTS["medium-replay"]
    planner, executor = DiffusionPlanner.load(directory), load_executor(directory)
    alone = _closed_loop(planner, executor, replace(REWARD_GOAL, goal="maximize:vx"), 6, 300, samples=8)
    tall = _closed_loop(planner, executor, REWARD_GOAL, 6, 300, samples=8)
    steps_tall, steps_alone = np.asarray(tall["per_episode"]["steps"]), alone["per_episode"]["steps"]
    assert np.sum(steps_tall >= np.max(steps_alone) + 80) >= 4, (steps_tall, steps_alone)
    assert tall["height_mean"] > alone["height_mean"] + 0.05, (tall["height_mean"], alone["height_mean"])


def test_bc_baseline_stays_up_for_a_while():
    policy = load_bc(ASSETS / "checkpoints" / LEVEL_CHECKPOINTS["medium-expert"])
    m = run_policy(policy, get_world("hopper"), 2, max_steps=100)
    assert (m["steps"] == 100).all() and (m["speed"] > 0.3).all()


@pytest.mark.parametrize(
    "flags, expect",
    [
        ((), {n: (2, ("vx",)) for n in ("faster", "slower", "rewards")}),  # the world's: no scenario has its own
        (
            ("--replan-every", "3", "--held-dims", "vx,z"),
            {n: (3, ("vx", "z")) for n in ("faster", "slower", "rewards")},
        ),
        (("--held-dims", "none"), {"faster": (2, ()), "slower": (2, ())}),
    ],
)
def test_cli_replan_and_held_dims_are_the_worlds_unless_given_for_all(flags, expect):
    from dog_core.cli import parse

    for name, (every, held) in expect.items():
        command = "rewards" if name == "rewards" else "evaluate"
        args = parse([command, *(("--scene", "hopper") if command == "evaluate" else ()), *flags])
        base, fixed = args.agent(WORLD.agent_defaults(), SCENE.state_dims)
        sc = REWARD_GOAL if name == "rewards" else HOPPER_SCENARIOS[name]
        cfg = scenario_agent_config(sc, base, SCENE.state_dims, fixed)
        assert (cfg.replan_every, tuple(SCENE.state_dims[d] for d in cfg.held_dims)) == (every, held), name


def _cli(*args: str):
    return run_dog(*args)


@pytest.mark.parametrize(
    "args, needle",
    [
        (("evaluate", "--scene", "hopper", "--scenario", "sideways"), "sideways"),
        (("evaluate", "--scene", "hopper", "--goal", "maximize:speed"), "speed"),
        (("evaluate", "--scene", "hopper", "--obstacle", "circle,cx=1,cy=1,r=1"), "--obstacle"),
        (("rewards", "--levels", "expert-ish"), "expert-ish"),
        (("rewards", "--levels", "medium-expert", "--goal", "maximize:height"), "height"),
        (("evaluate", "--scene", "hopper", "--held-dims", "vx,speed"), "speed"),
        (("evaluate", "--scene", "maze2d-open", "--held-dims", "speed"), "--held-dims: unknown dim 'speed'"),
    ],
)
def test_cli_refuses_bad_hopper_input_in_one_line(args, needle):
    r = _cli(*args)
    assert r.returncode != 0
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in r.stderr, r.stderr
