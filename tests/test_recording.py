"""Rollouts recorded to rerun .rrd files, read back with rerun's own reader: entities, row counts
against the steps and replans run, the static world, a bad path, a disk error, and SIGINT/SIGTERM
on a real subprocess leaving a readable file."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import column_values, read_rrd

from dog_core.goals import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent, AgentConfig
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.recording import RecordingError
from dog_core.shapes import parse_shape
from dog_core.worlds.maze import get_layout
from dog_core.worlds.maze.env import PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from dog_core.worlds.registry import get_scene, get_world

SCENE = get_scene("maze2d-open")


@pytest.fixture(scope="module")
def models():
    return DiffusionPlanner.load(SCENE.checkpoint_dir), load_executor(SCENE.checkpoint_dir)


def recorder(path, layout, obstacles=()):
    return get_world(SCENE.name).recorder(path, "test", "test", obstacles=obstacles)


def test_agent_rollout_recording_matches_what_ran(models, tmp_path):
    planner, executor = models
    layout = get_layout("open")
    box = parse_shape("box,x0=3.5,y0=2.5,x1=4.5,y1=4.5")
    env = PointMazeEnv(layout, obstacles=[box])
    goal = parse_goal("reach:x=5,y=3,at=any ; avoid:box,x0=3.5,y0=2.5,x1=4.5,y1=4.5,w=20", planner.state_dims)
    agent = Agent(
        planner,
        executor,
        goal,
        SamplerSettings(samples=4, method="ddim", steps=3, scale=0.1),
        AgentConfig(replan_every=10, max_steps=35),
    )
    path = tmp_path / "run.rrd"
    rec = recorder(path, layout, obstacles=[box])
    rollout = agent.run(MazeEpisodes(env, np.array([[3.0, 3.0], [2.0, 2.0]])), observer=rec, episode_names=["a", "b"])
    rec.close()
    assert rollout.recording_error is None
    rows, static, chunks = read_rrd(path)
    n_walls = sum(1 for i, j in zip(*layout.walls.nonzero()))
    assert static["/world/walls"] and static["/world/floor"]
    walls = column_values(chunks["/world/walls"], "Boxes3D:half_sizes")
    assert len(walls) == n_walls
    assert rows["/world/obstacles/boxes"] == 1
    replans = len(rollout.plan_seconds)
    assert replans == 4  # steps 0, 10, 20, 30
    for name in ("a", "b"):
        steps = int(rollout.done_step[0])
        assert rows[f"/world/{name}/agent"] == steps + 1  # the start and every env step
        assert rows[f"/speed/{name}"] == steps + 1
        assert rows[f"/action/{name}"] == steps
        assert rows[f"/energy/{name}/total"] == steps and rows[f"/energy/{name}/avoid"] == steps
        assert rows[f"/world/{name}/plans"] == replans and rows[f"/world/{name}/chosen"] == replans
        assert rows[f"/planning/{name}/latency_ms"] == replans and rows[f"/planning/{name}/replan"] == replans
        assert rows[f"/events/{name}"] >= 1  # the goal
        assert f"/world/{name}/trail" in rows
        strips = column_values(chunks[f"/world/{name}/plans"], "LineStrips3D:strips")
        assert len(strips) == replans * 4 and len(strips[0]) == planner.horizon  # N plans of H points each
    props = {c.entity_path for chunk in chunks.values() for c in chunk}
    assert "/__properties/dog" in props
    texts = [str(v) for v in column_values(chunks["/planning/a/replan"], "TextLog:text")]
    assert any("reach:x=5,y=3" in t and "4 samples" in t for t in texts)


def test_bad_path_is_refused_with_its_reason(tmp_path):
    layout = get_layout("open")
    with pytest.raises(RecordingError, match="does not exist"):
        recorder(tmp_path / "missing" / "x.rrd", layout)
    with pytest.raises(RecordingError, match="is a directory"):
        recorder(tmp_path, layout)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "dog_core",
            "evaluate",
            "--scenario",
            "to-destination",
            "--episodes",
            "1",
            "--record",
            str(tmp_path / "nope" / "x.rrd"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2 and "error: cannot record to" in r.stderr and "does not exist" in r.stderr


def test_a_disk_error_stops_the_recording_not_the_rollout(models, tmp_path, monkeypatch):
    planner, executor = models
    layout = get_layout("open")
    rec = recorder(tmp_path / "full.rrd", layout)

    def disk_full(**_):
        raise RuntimeError("Failed to write: No space left on device (os error 28)")

    monkeypatch.setattr(rec.rec, "flush", disk_full)
    agent = Agent(
        planner,
        executor,
        parse_goal("reach:x=5,y=5", planner.state_dims),
        SamplerSettings(samples=2, method="ddim", steps=2),
        AgentConfig(replan_every=10, max_steps=12),
    )
    rollout = agent.run(MazeEpisodes(PointMazeEnv(layout), np.array([[3.0, 3.0]])), observer=rec)
    assert np.isfinite(rollout.states[0, -1]).all()  # the rollout ran to the end
    assert "No space left" in rollout.recording_error and not rec.active
    rec.log_step("x", 1, np.zeros(4), None)  # a stopped recorder ignores further logs
    rec.close()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_evaluate_leaves_a_readable_recording(tmp_path, sig):
    path = tmp_path / "cut.rrd"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dog_core",
            "evaluate",
            "--scenario",
            "unintentional",
            "--episodes",
            "2",
            "--max-steps",
            "100000",
            "--samples",
            "2",
            "--steps",
            "2",
            "--replan-every",
            "50",
            "--record",
            str(path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,  # SIGINT as in a terminal, even when the suite runs as a background job
        text=True,
    )
    try:
        assert "recording every episode" in proc.stdout.readline()

        def agent_rows() -> int:
            try:
                return read_rrd(path)[0]["/world/unintentional/guided/ep_000/agent"]
            except Exception:  # noqa: BLE001 - the file is being written
                return 0

        end = time.time() + 120
        while agent_rows() < 50 and time.time() < end and proc.poll() is None:
            time.sleep(0.5)
        if agent_rows() < 50:  # say why: the child's exit and stderr, or its state after 120 s
            exited = proc.poll()
            err = proc.stderr.read()[-2000:] if exited is not None else "(still running)"
            size = path.stat().st_size if path.exists() else None
            raise AssertionError(f"the recording never got going: exit {exited}, {size} bytes written, stderr: {err}")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted" in err
    rows, static, _ = read_rrd(path)
    n0 = rows["/world/unintentional/guided/ep_000/agent"]
    n1 = rows["/world/unintentional/guided/ep_001/agent"]
    assert n0 >= 50 and abs(n1 - n0) <= 1  # the interrupt may land between the two episodes' logs of a step
    assert abs(rows["/speed/unintentional/guided/ep_000"] - n0) <= 1 and static["/world/walls"]


def _default_sigint() -> None:
    """A background job's children start with SIGINT ignored (and then Python never raises
    KeyboardInterrupt): restore the default so the child sees Ctrl-C as a user's terminal sends it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def resident_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS:"))


def test_one_file_per_rollout_keeps_memory_flat_and_each_file_whole(tmp_path):
    """The playground writes a file per Run. rerun 0.41 kept what every stream (and every default
    blueprint) logged after it closed, ~2-3 MB a file: a busy server grew 1 GB in ten minutes."""
    world = get_world(SCENE.name)
    plans = np.random.default_rng(0).random((64, 64, 4)).astype(np.float32)

    def one_rollout(k: int):
        rec = world.recorder(tmp_path / f"r{k}.rrd", "test", f"rollout {k}", blueprint=False)
        rec.new_trail("rollout")
        for t in range(60):
            rec.log_step("rollout", t, plans[0, t] + k, None, {"total": 1.0})
        for t in range(0, 60, 12):
            rec.log_replan("rollout", t, plans, plans[:, 0, 0], 0, "reach:x=1,y=1", "s", 1.0)
        rec.close()

    for k in range(5):  # warm-up: the pool, rerun's threads
        one_rollout(k)
    before = resident_mb()
    for k in range(5, 45):
        one_rollout(k)
    grown = resident_mb() - before
    assert grown < 30, f"40 rollout files grew the process by {grown:.0f} MB"  # before the fix: 80-120
    for k in (5, 44):  # each file holds its own rollout and the static world, whole
        rows, static, chunks = read_rrd(tmp_path / f"r{k}.rrd")
        assert static["/world/walls"] and rows["/world/rollout/agent"] == 60 and rows["/world/rollout/plans"] == 5
        assert column_values(chunks["/world/rollout/agent"], "Points3D:positions")[0][0] == pytest.approx(
            plans[0, 0, 0] + k
        )
