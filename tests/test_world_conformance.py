"""What every registered world must do, end to end on a tiny dataset and model made here: generate
its data, train its planner and executor a few steps, sample a goal-guided plan distribution, run
one closed-loop episode of its first goal-carrying scenario, and write a recording rerun reads
back. A new world gets these checks by being registered."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import read_rrd

from dog_core.commands.generate import Generate
from dog_core.commands.generate import run as generate
from dog_core.commands.train import Train
from dog_core.commands.train import run as train
from dog_core.evaluation.evaluate import evaluate_scenario, scenario_agent_config
from dog_core.goals import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.guided import sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import World
from dog_core.worlds.registry import FAMILIES, worlds

TINY_DATA = {
    "maze": {"steps": 3000},
    "locomotion": {"steps": 3000, "level": "medium", "workers": 1},
    "door": {"steps": 1000, "workers": 1},
}
"""The smallest dataset each family's generator makes in a second or two (the locomotion family's
first world, the hopper, records its shipped medium policy)."""


def one_world_per_family() -> list[World]:
    first = {}
    for w in worlds().values():
        first.setdefault(w.scene.family, w)
    assert set(first) == set(FAMILIES)
    return list(first.values())


@pytest.fixture(scope="module", params=one_world_per_family(), ids=lambda w: w.scene.family)
def trained(request, tmp_path_factory):
    """(world, planner, executor) trained for a few steps on a tiny dataset of the world's own."""
    import os

    world: World = request.param
    root = tmp_path_factory.mktemp(f"{world.scene.family}-data")
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        dataset_id = f"test/{world.scene.family}-tiny-v0"
        kw = TINY_DATA.get(world.scene.family, {"steps": 3000})
        generate(Generate(scene=world.scene.name, dataset_id=dataset_id, quiet=True, **kw))
        out = tmp_path_factory.mktemp(f"{world.scene.family}-model")
        train(
            Train(
                scene=world.scene.name,
                out=str(out),
                dataset_id=dataset_id,
                planner_steps=30,
                executor_steps=30,
                quiet=True,
            )
        )
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    planner, executor = DiffusionPlanner.load(out), load_executor(out)
    return world, planner, executor


def goal_scenario(world: World):
    return next(sc for sc in world.scenarios().values() if sc.goal)


def test_the_model_knows_its_worlds_dims(trained):
    world, planner, _ = trained
    assert planner.state_dims == world.scene.state_dims
    assert planner.meta["scene"] == world.scene.name


def test_guided_sampling_from_the_worlds_start(trained):
    world, planner, _ = trained
    start = world.start_state(None)
    sc = goal_scenario(world)
    settings = sc.sampler(replace(world.sampler_defaults(), samples=4, method="ddim", steps=3))
    plan = sample_plans(planner, parse_goal(sc.goal, world.scene.state_dims), start, settings, seed=0)
    assert plan.plans.shape == (1, 4, planner.horizon, world.scene.state_dim)
    np.testing.assert_allclose(plan.plans[0, :, 0], np.tile(start, (4, 1)), atol=1e-5)  # step 0 is the start
    assert np.isfinite(plan.energy).all() and set(plan.terms) and 0 <= plan.chosen[0] < 4


def test_one_closed_loop_episode_recorded_and_read_back(trained, tmp_path):
    world, planner, executor = trained
    sc = goal_scenario(world)
    settings = sc.sampler(replace(world.sampler_defaults(), samples=2, method="ddim", steps=2))
    cfg = scenario_agent_config(sc, world.agent_defaults(), world.scene.state_dims, set())

    cfg = replace(cfg, max_steps=12)
    path = tmp_path / "episode.rrd"
    rec = world.recorder(path, planner.checkpoint_id, "conformance")
    res = evaluate_scenario(world, planner, executor, sc, 1, settings, cfg, recorder=rec)
    rec.close()
    states = res.rollout.states[0]
    steps = int(res.rollout.done_step[0])
    assert 1 <= steps <= 12 and np.isfinite(states[: steps + 1]).all()
    assert len(res.rollout.plan_seconds) >= 1 and res.metrics["episodes"] == 1
    assert world.summary_line(res.metrics)  # the world's measures are there to print
    rows, static, _ = read_rrd(path)
    name = f"{sc.name}/guided/ep_000"
    assert rows[f"/action/{name}"] == steps and rows[f"/energy/{name}/total"] == steps
    assert rows[f"/world/{name}/plans"] == len(res.rollout.plan_seconds)
    assert any(p.startswith(f"/world/{name}/") and p != f"/world/{name}/plans" for p in rows)  # the agent drawn
    assert any(static.get(p) for p in rows if p.startswith("/world/")), "no static scene"


@pytest.mark.parametrize("world", list(worlds().values()), ids=lambda w: w.scene.name)
def test_every_scene_has_scenarios_it_can_run(world):
    """Every scene's default start and named scenarios pass its own checks (no target in a wall)."""
    world.start_state(None)
    assert any(sc.goal for sc in world.scenarios().values())
    for sc in world.scenarios().values():
        world.check_goal(sc.goal, sc.obstacles)
    assert set(world.bench_scenarios) <= set(world.scenarios()) and world.bench_scenarios


def test_an_agent_runs_episode_after_episode(trained):

    from dog_core.planning.agent import Agent

    world, planner, executor = trained
    sc = goal_scenario(world)
    settings = sc.sampler(replace(world.sampler_defaults(), samples=2, method="ddim", steps=2))
    agent = Agent(planner, executor, parse_goal(sc.goal, world.scene.state_dims), settings)
    agent.config = replace(world.agent_defaults(), max_steps=8)
    for seed in (0, 1):  # the second run starts afresh: nothing followed from the first
        out = agent.run(world.episodes(1, seed), seed=seed)
        assert np.isfinite(out.states[0, 0]).all() and len(out.plan_seconds) >= 1
