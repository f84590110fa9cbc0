"""The generated held-out suite: seeded and versioned, every case feasible, run as one batch and
scored by each case's own goal."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from cli_runner import run_dog

from dog_core.errors import DogError
from dog_core.shapes import parse_shape
from dog_core.worlds.maze.suite import FAMILIES, path_exists, random_cases
from dog_core.worlds.registry import get_world

WORLD = get_world("maze2d-open")


def test_a_seed_names_the_same_feasible_cases():
    cases = random_cases(WORLD.layout, FAMILIES, 8, seed=3)
    assert cases == random_cases(WORLD.layout, FAMILIES, 8, seed=3)
    assert cases != random_cases(WORLD.layout, FAMILIES, 8, seed=4)
    assert [c.family for c in cases] == [f for f in FAMILIES for _ in range(8)]
    for c in cases:
        shapes = [parse_shape(o) for o in c.obstacles]
        assert WORLD.layout.is_free_point(*c.start, 0.1) and all(s.distance(*c.start) > 0.1 for s in shapes)
        WORLD.check_goal(c.goal, c.obstacles)  # a target off the floor or inside an obstacle is refused
        if c.family in ("obstacles", "mix"):
            target = [float(v.split("=")[1]) for v in c.goal.split(";")[0].split(":")[1].split(",")[:2]]
            assert shapes and path_exists(WORLD.layout, shapes, c.start, tuple(target))
    walls = [
        s
        for c in random_cases(WORLD.layout, ("obstacles",), 30, seed=0)
        for s in map(parse_shape, c.obstacles)
        if hasattr(s, "x0") and max(s.x1 - s.x0, s.y1 - s.y0) >= 2.0
    ]
    assert walls, "no wall 2-2.5 m long across the way in 30 obstacle cases"


def test_a_suite_that_cannot_be_placed_says_how_many_it_placed():
    from dog_core.worlds.maze.layouts import parse_layout

    corridor = parse_layout("####\n#OO#\n####", name="corridor")  # no partial value 1.5 m from any start
    with pytest.raises(DogError, match=r"placed only 0 of 3 partial cases"):
        random_cases(corridor, ("partial",), 3, seed=0)
    with pytest.raises(DogError, match="unknown suite family"):
        random_cases(WORLD.layout, ("sideways",), 1, seed=0)


def test_guided_reaches_more_suite_targets_than_unguided():
    from dog_core.evaluation.suite import run_suite
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner

    d = WORLD.scene.checkpoint_dir
    planner, executor = DiffusionPlanner.load(d), load_executor(d)
    cases = random_cases(WORLD.layout, ("reach",), 8, seed=11)
    settings = replace(WORLD.sampler_defaults(), samples=4)
    config = replace(WORLD.agent_defaults(), max_steps=200)
    guided = run_suite(WORLD, planner, executor, cases, settings, config)
    unguided = run_suite(WORLD, planner, executor, cases, replace(settings, scale=0.0), config)
    done = guided.rollout.done_step
    assert (done[guided.success] < 200).all()  # an episode ends on arrival
    assert guided.success.mean() >= unguided.success.mean() + 0.4, (guided.success, unguided.success)


def test_the_suite_from_the_command_line(tmp_path):
    out, fig = tmp_path / "suite.json", tmp_path / "failures.png"
    args = ["--suite", "random", "--cases", "1", "--seed", "2", "--max-steps", "20", "--samples", "2"]
    r = run_dog("evaluate", *args, "--json", str(out), "--plot", str(fig))
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert set(report["families"]) == set(FAMILIES) and len(report["cases"]) == len(FAMILIES)
    assert report["suite"] == {"name": "random", "version": 1, "seed": 2, "per_family": 1}
    assert "| obstacles | 1 |" in r.stdout and fig.stat().st_size > 0
    solid = [c for c in report["cases"] if c["obstacles"]]
    assert all("avoid:" in c["goal_run"] and "margin=0.25,w=20" in c["goal_run"] for c in solid)
    r = run_dog("evaluate", "--scene", "hopper", "--suite", "random")
    assert r.returncode == 2 and r.stderr.strip().startswith("error: --suite is not for hopper")


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--method", "rank"], "--method: not for --suite"),
        (["--go-on"], "--go-on: not for --suite"),
        (["--families", " , "], "--families is empty"),
        (["--goal", "reach:x=1,y=1"], "--suite draws its own"),
    ],
)
def test_the_suite_refuses_flags_it_would_ignore(flags, needle):
    r = run_dog("evaluate", "--suite", "random", "--cases", "1", *flags)
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
