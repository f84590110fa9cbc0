"""`python -m dog_core evaluate`: outputs a user can analyse, and one-line refusals of bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_runner import run_dog

from dog_core.worlds.maze.scenarios import SCENARIOS, get_scenarios
from dog_core.worlds.registry import get_world


def run_cli(*args):
    return run_dog("evaluate", *args)


def test_evaluate_writes_json_trajectories_and_plot(tmp_path):
    out_json, out_npz, out_png = tmp_path / "r.json", tmp_path / "t.npz", tmp_path / "f.png"
    r = run_cli(
        "--scenario",
        "hybrid",
        "--episodes",
        "3",
        "--max-steps",
        "60",
        "--samples",
        "4",
        "--steps",
        "4",
        "--method",
        "guided",
        "--method",
        "rank",
        "--json",
        str(out_json),
        "--trajectories",
        str(out_npz),
        "--plot",
        str(out_png),
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(out_json.read_text())
    m = report["scenarios"]["hybrid"]["guided"]
    for key in (
        "goal",
        "episodes",
        "success_rate",
        "description",
        "final_distance_mean",
        "path_length_mean",
        "endpoint_mean",
        "endpoint_std",
        "obstacle_contact_rate",
        "plan_latency_ms_p50",
        "plan_latency_ms_p95",
    ):
        assert key in m, key
    assert m["episodes"] == 3 and "rank" in report["scenarios"]["hybrid"]
    assert m["guidance_scale"] == get_world("maze2d-open").sampler_defaults().scale  # no --scale: the world's
    assert report["scenarios"]["hybrid"]["rank"]["guidance_scale"] == 0.0  # sample-and-rank: unguided
    assert m["warm_start"] is True and "warm_start" not in SCENARIOS["hybrid"].agent  # no --warm-start: the world's
    data = np.load(out_npz)
    states = data["hybrid/guided/states"]
    assert states.shape == (3, 61, 4) and list(data["dims"]) == ["x", "y", "vx", "vy"]
    np.testing.assert_allclose(states[:, 0, :2], [[3.0, 3.0]] * 3)
    assert json.loads(str(data["obstacles"]))["hybrid"] == list(SCENARIOS["hybrid"].obstacles)
    assert out_png.stat().st_size > 10_000


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "moonwalk"], "unknown scenario 'moonwalk'"),
        (["--goal", "reach:x=1;;teleport:y=2"], "unknown goal term 'teleport'"),
        (["--goal", "maximize:z"], "lacks"),
        (["--goal", "reach:x=0,y=0"], "outside the maze"),
        (["--obstacle", "circle,cx=3"], "missing"),
        (["--goal", "reach:x=5,y=5", "--start", "0", "0"], "inside a wall"),
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--warm-fraction", "1.5"], "--warm-fraction must be in (0, 1]"),
        (
            ["--goal", "reach:x=4,y=3", "--obstacle", "box,x0=3.5,y0=2.5,x1=4.5,y1=4.5"],
            "'reach:x=4,y=3' and the solid obstacle 'box,x0=3.5,y0=2.5,x1=4.5,y1=4.5' can never both hold",
        ),
        (["--goal", "partial:x=9"], "'partial:x=9' asks x = 9, outside the maze's free floor"),
        (["--goal", "above:x=3 ; below:x=2"], "'above:x=3' and 'below:x=2' can never both hold"),
        (["--json", "/nonexistent/r.json"], "--json /nonexistent/r.json: folder /nonexistent does not exist"),
        (["--plot", "figure.txt"], "--plot figure.txt: a figure must be an image file"),
        (["--suite", "random", "--trajectories", "t.json"], "--trajectories t.json: the file must end in .npz"),
        (
            ["--goal", "reach:x=3,y=4 ; avoid:circle,cx=3,cy=4,r=0.6"],
            "'reach:x=3,y=4' and 'avoid:circle,cx=3,cy=4,r=0.6' can never both hold",
        ),
    ],
)
def test_evaluate_refuses_bad_input(args, message):
    r = run_cli(*args, "--episodes", "1", "--max-steps", "5") if "--episodes" not in args else run_cli(*args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_target_near_the_edge_of_an_avoided_region_is_allowed_and_a_pipe_is_an_output(tmp_path):
    import os

    from dog_core.commands.common import check_outputs
    from dog_core.errors import DogError

    world = get_world("maze2d-open")
    world.check_goal("reach:x=2,y=2 ; avoid:circle,cx=2.4,cy=2,r=0.5", ())  # (1.6, 2) meets both
    with pytest.raises(DogError, match="more than 0.5 from its edge"):
        world.check_goal("reach:x=2,y=2 ; avoid:circle,cx=2,cy=2,r=0.6", ())
    os.mkfifo(tmp_path / "pipe")
    check_outputs(json=(str(tmp_path / "pipe"), "json"))  # not a regular file (a pipe, /dev/stdout): as given
    with pytest.raises(DogError, match="must end in .npz"):
        check_outputs(trajectories=("runs.NPZ", "npz"))  # np.savez would write runs.NPZ.npz


def test_a_goal_met_where_it_starts_needs_no_plan_and_reports_it(tmp_path):
    out = tmp_path / "r.json"
    r = run_cli("--goal", "reach:x=3,y=3", "--start", "3", "3", "--episodes", "2", "--json", str(out))
    assert r.returncode == 0 and "plan p50 -" in r.stdout, r.stderr
    m = json.loads(out.read_text())["scenarios"]["custom"]["guided"]
    assert m["success_rate"] == 1.0 and m["plan_latency_ms_p50"] is None


def test_all_scenarios_are_defined():
    names = [s.name for s in get_scenarios("all")]
    assert names == [
        "unintentional",
        "to-destination",
        "stay-close",
        "move-faraway",
        "direction",
        "partial-x1",
        "partial-x5",
        "zero-shot",
        "hybrid",
    ]


def test_scenarios_run_with_the_worlds_defaults_and_flags_override_them(tmp_path):
    out = tmp_path / "r.json"
    common = ("--episodes", "1", "--max-steps", "30", "--samples", "2", "--steps", "3", "--json", str(out))
    assert all(sc.scale is None and not sc.agent for sc in SCENARIOS.values())  # no settings of their own
    r = run_cli("--scenario", "move-faraway", *common)
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    m, world = report["scenarios"]["move-faraway"]["guided"], get_world("maze2d-open")
    assert m["warm_start"] is world.agent_defaults().warm_start and m["lookahead"] == world.agent_defaults().lookahead
    assert report["settings"]["guide_schedule"] == world.sampler_defaults().guide_schedule
    r = run_cli(
        "--scenario", "move-faraway", "--no-warm-start", "--warm-fraction", "0.2", "--lookahead", "1",
        "--guide-schedule", "flat", *common,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert report["scenarios"]["move-faraway"]["guided"]["warm_start"] is False
    assert report["scenarios"]["move-faraway"]["guided"]["lookahead"] == 1
    assert report["settings"]["warm_fraction"] == 0.2 and report["settings"]["guide_schedule"] == "flat"


@pytest.mark.parametrize("scene, scenario", [("maze2d-open", "to-destination"), ("hopper", "faster")])
def test_every_world_writes_its_executed_states_and_a_recording(scene, scenario, tmp_path):
    from conftest import read_rrd

    from dog_core.worlds.registry import get_scene

    npz, rrd = tmp_path / "t.npz", tmp_path / "r.rrd"
    args = ("--scene", scene, "--scenario", scenario, "--episodes", "2", "--max-steps", "20", "--samples", "2")
    r = run_cli(*args, "--steps", "3", "--trajectories", str(npz), "--record", str(rrd))
    assert r.returncode == 0, r.stderr
    data = np.load(npz)
    states = data[f"{scenario}/guided/states"]
    assert list(data["dims"]) == list(get_scene(scene).state_dims) and states.shape == (2, 21, len(data["dims"]))
    assert np.isfinite(states[:, 0]).all()
    rows, _, _ = read_rrd(rrd)
    for e in range(2):
        steps = int(np.isfinite(states[e, :, 0]).sum()) - 1
        assert rows[f"/action/{scenario}/guided/ep_{e:03d}"] == steps


def test_a_typed_goal_reports_success_ends_on_arrival_and_its_obstacle_is_avoided(tmp_path):
    out = tmp_path / "r.json"
    box = "box,x0=3.6,y0=4.4,x1=4.4,y1=5.4"
    common = ("--start", "1", "5", "--goal", "reach:x=5,y=5", "--episodes", "4", "--samples", "4", "--steps", "3")
    r = run_cli(*common, "--obstacle", box, "--json", str(out), "--max-steps", "300")
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())["scenarios"]["custom"]["guided"]
    assert m["goal"] == f"reach:x=5,y=5 ; avoid:{box},margin=0.25,w=20" and m["ends_on_arrival"]
    assert set(m["term_success_rate"]) == {"reach", "avoid"} and 0.0 <= m["success_rate"] <= 1.0
    assert len(m["success"]) == 4
    r = run_cli(*common, "--obstacle", box, "--no-avoid-obstacles", "--go-on", "--max-steps", "30", "--json", str(out))
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())["scenarios"]["custom"]["guided"]
    assert m["goal"] == "reach:x=5,y=5" and not m["ends_on_arrival"]
