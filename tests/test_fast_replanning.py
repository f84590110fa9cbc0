"""Interactive-rate replanning: warm starts really start from the shifted last plans and run only
the remaining steps, and `python -m dog_core bench` runs end to end on a tiny setting."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dog_core.cli import main
from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.planning.agent import anchor_plans, shift_plans
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_scene


@pytest.fixture(scope="module")
def planner():
    return DiffusionPlanner.load(get_scene("maze2d-open").checkpoint_dir)


def count_calls(planner):
    calls = []
    handle = planner.model.register_forward_hook(lambda *a: calls.append(1))
    return calls, handle


def test_warm_start_runs_only_the_late_steps_and_keeps_the_plans(planner):
    goal = parse_goal("reach:x=5,y=5,at=any", planner.state_dims)
    start = np.array([[3.0, 3.0, 0.0, 0.0]], np.float32)
    cold_settings = SamplerSettings(samples=16, method="ddim", steps=10, scale=0.0)
    calls, handle = count_calls(planner)
    try:
        cold = sample_plans(planner, goal, start, cold_settings, seed=0)
        n_cold = len(calls)
        warm = sample_plans(planner, goal, start, cold_settings, seed=1, init=cold.plans)
        n_warm = len(calls) - n_cold
    finally:
        handle.remove()
    assert n_cold == 10 and n_warm == 5  # warm_fraction 0.5 of the schedule: 5 of 10 DDIM steps
    other = sample_plans(planner, goal, start, cold_settings, seed=1)
    warm_gap = np.abs(warm.plans[..., :2] - cold.plans[..., :2]).mean()
    cold_gap = np.abs(other.plans[..., :2] - cold.plans[..., :2]).mean()
    assert warm_gap < 0.3 * cold_gap, (warm_gap, cold_gap)  # the warm plans stay near the ones they refine
    np.testing.assert_allclose(warm.plans[0, :, 0], np.repeat(start, 16, axis=0))
    with pytest.raises(DogError, match="warm-start plans"):
        sample_plans(planner, goal, start, cold_settings, init=cold.plans[:, :4])


def test_shift_plans_drops_the_past_and_extends_the_end():
    plans = np.zeros((1, 2, 8, 4), np.float32)
    plans[..., 0] = np.arange(8)  # x = i, moving at vx = 50 m/s so one plan step of stride 2 is 1 m
    plans[..., 2] = 50.0
    out = shift_plans(plans, 3, ((0, 2), (1, 3)), 0.02)
    np.testing.assert_allclose(out[0, 0, :5, 0], [3, 4, 5, 6, 7])
    np.testing.assert_allclose(out[0, 0, 5:, 0], [8, 9, 10])
    assert out.shape == plans.shape


def test_anchor_plans_moves_the_plans_onto_the_agent():
    plans = np.zeros((2, 3, 5, 4), np.float32)
    plans[..., 0] = np.arange(5)
    now = np.array([[1.0, 2.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0]], np.float32)
    out = anchor_plans(plans, now, ((0, 2), (1, 3)))
    np.testing.assert_allclose(out[0, :, :, 0], np.arange(5)[None].repeat(3, 0) + 1.0)
    np.testing.assert_allclose(out[0, :, 1:, 1], 2.0)
    np.testing.assert_allclose(out[:, :, 0], now[:, None].repeat(3, 1))


def test_bench_tiny_reports_every_configuration(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--tiny", "--device", "cpu", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    names = [c["name"] for c in report["configs"]]
    assert names[0] == "reference" and len(names) >= 4 and report["device"] == "cpu"
    for c in report["configs"]:
        assert c["p50_ms"] > 0 and c["p95_ms"] >= c["p50_ms"] and c["speedup"] > 0
        assert set(c["success"]) == {"to-destination", "zero-shot"}
    assert report["fastest_keeping_quality"] in names
    assert {(r["samples"], r["horizon"]) for r in report["scaling"]["rows"]} >= {(16, 64), (256, 64), (64, 128)}
    assert report["recording"]["on"]["p50_ms"] > 0 and report["recording"]["off"]["ms_per_env_step"] > 0
    assert "| reference |" in capsys.readouterr().out
    assert report["full_chain"] is None  # the smoke run leaves the literal chain out: timed below


def test_full_chain_times_every_step_of_the_schedule():
    """`bench`'s full-chain row: one cold replan over the whole training schedule (the hopper's
    100 steps here; the maze's 1000 take the full bench's time)."""
    from dog_core.evaluation.bench import default_configs, full_chain_ms
    from dog_core.worlds.registry import get_world

    world = get_world("hopper")
    planner = DiffusionPlanner.load(world.scene.checkpoint_dir)
    out = full_chain_ms(world, planner, default_configs(2)[0], samples=2)
    assert out["steps"] == planner.diffusion.n_steps == 100 and out["ms"] > 0


def test_shift_plans_extends_each_named_position_velocity_pair():
    # hopper-like: dims (z, a, vz, va) with pairs (0, 2), (1, 3), 0.008 s per plan step
    plans = np.zeros((1, 4, 4), np.float32)
    plans[..., 0] = 1.0 + 0.008 * np.arange(4)  # z rising at vz = 1
    plans[..., 2] = 1.0
    plans[..., 1] = 0.5  # a held still, va = 0
    out = shift_plans(plans, 2, ((0, 2), (1, 3)), 0.008)
    np.testing.assert_allclose(out[0, :, 0], 1.0 + 0.008 * np.arange(2, 6), rtol=1e-6)
    np.testing.assert_allclose(out[0, :, 1], 0.5)


def test_the_fast_planner_is_small_and_says_what_it_is():
    scene = get_scene("maze2d-open")
    fast = DiffusionPlanner.load(scene.playground_checkpoint_dir)
    assert scene.playground_checkpoint_dir != scene.checkpoint_dir  # the playground's own model
    for path in scene.playground_checkpoint_dir.iterdir():
        assert path.stat().st_size < 10 * 1024 * 1024, path
    unet = fast.meta["unet"]
    assert unet["activation"] == "silu" and unet["dim_mults"] == [1, 2] and fast.meta["train_steps"] >= 10_000
    assert fast.meta["dataset_id"] == "dog/maze2d-open-v0" and (fast.horizon, fast.stride) == (64, 2)


def test_the_fast_planner_keeps_zero_shot_in_closed_loop():
    """The playground's planner must still find the way round a wall it never saw, with its own
    sampler (warm DDIM 10 through the model at 2/3 of the scenario's scale, 0.2: 97% of 100 episodes
    in the bench, README); unguided it mostly fails."""
    from dataclasses import replace

    from dog_core.evaluation.evaluate import evaluate_scenario
    from dog_core.models.executor import load_executor
    from dog_core.planning.agent import AgentConfig
    from dog_core.worlds.maze.scenarios import SCENARIOS
    from dog_core.worlds.registry import get_world

    scene = get_scene("maze2d-open")
    fast = DiffusionPlanner.load(scene.playground_checkpoint_dir)
    executor = load_executor(scene.playground_checkpoint_dir)
    sc = SCENARIOS["zero-shot"]
    settings = SamplerSettings(samples=8, method="ddim", steps=10, scale=0.2, warm_fraction=0.5)
    agent = AgentConfig(replan_every=12, max_steps=400, warm_start=True)
    rate = {}
    for name, s in (("guided", settings), ("unguided", replace(settings, scale=0.0))):
        out = evaluate_scenario(get_world("maze2d-open"), fast, executor, sc, 20, s, agent)
        rate[name] = out.metrics["success_rate"]
    assert rate["guided"] >= 0.8 and rate["guided"] >= rate["unguided"] + 0.3, rate
