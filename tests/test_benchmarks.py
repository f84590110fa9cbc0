"""The benchmark scripts under benchmarks/ run end to end on a tiny setting and report what they claim."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run_tiny(script: str, out: Path) -> subprocess.CompletedProcess:
    """benchmarks/<script> --tiny --json OUT, which must succeed."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), "--tiny", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def test_guidance_options_tiny_reports_each_variant_and_guidance_helps(tmp_path):
    out = tmp_path / "options.json"
    proc = _run_tiny("guidance_options.py", out)
    rows = {r["variant"]: r for r in json.loads(out.read_text())["rows"]}
    assert len(rows) == 3 and "| unguided (scale 0) |" in proc.stdout
    for row in rows.values():
        assert set(row["scenarios"]) == {"to-destination", "zero-shot", "hybrid"}
        for cell in row["scenarios"].values():
            assert 0.0 <= cell["plans_ok"] <= 1.0 and cell["p50_ms"] > 0
        assert 0.0 <= row["closed_loop_zero_shot"]["success"] <= 1.0
    guided = rows["base: the maze's default sampler"]["scenarios"]["to-destination"]["plans_ok"]
    unguided = rows["unguided (scale 0)"]["scenarios"]["to-destination"]["plans_ok"]
    # 16 plans from the centre towards (5, 5), 2.8 m off: measured 4 reach it within one plan, none
    # unguided (the default's plans no longer tear to the target; the flat schedule's did).
    assert guided >= unguided + 0.15, (guided, unguided)


def test_hopper_height_tiny_reports_every_row(tmp_path):
    out = tmp_path / "height.json"
    proc = _run_tiny("hopper_height.py", out)
    rows = json.loads(out.read_text())["rows"]
    assert [r["goal"] for r in rows] == ["", "maximize:z", "minimize:z"]
    for r in rows:
        assert r["steps_mean"] == 40 and 0.7 < r["height_mean"] < 2.0 and abs(r["speed_mean"]) < 5
    assert "| +0.50 | pitch +0.08 |" in proc.stdout  # the biased-expert probe ran


def test_fast_planner_tiny_compares_both_shipped_planners(tmp_path):
    out = tmp_path / "fast.json"
    proc = _run_tiny("fast_planner.py", out)
    rows = json.loads(out.read_text())["rows"]
    assert [Path(r["checkpoint"]).name for r in rows] == ["maze2d-open", "maze2d-open-fast"]
    for r in rows:
        assert r["step_ms"] > 0 and r["parameters"] > 0
        (cell,) = r["fractions"].values()
        assert cell["warm_replan_ms"] > 0 and 0.0 <= cell["zero-shot"] <= 1.0
    assert rows[1]["parameters"] < rows[0]["parameters"] and "| maze2d-open-fast |" in proc.stdout


@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium")
def test_page_render_tiny_times_the_redraw_of_each_scene(tmp_path):
    out = tmp_path / "render.json"
    proc = _run_tiny("page_render.py", out)
    rows = json.loads(out.read_text())["rows"]
    assert [r["segments"] for r in rows] == [64 * 63, 64 * 16]  # the full fan, then the playground's
    for r in rows:
        assert r["updates"] >= 2 and 0 < r["p50_ms"] < 5000, r
    assert "| the playground: no shadows, thinned fan |" in proc.stdout


def test_endpoint_share_tiny_reads_the_fan_off_the_wire_before_and_after_clicks(tmp_path):
    out = tmp_path / "share.json"
    proc = _run_tiny("endpoint_share.py", out)
    result = json.loads(out.read_text())
    assert len(result["rows"]) == 3 and "| **mean** |" in proc.stdout
    for r in result["rows"]:
        assert r["plans"] > 1 and all(0.0 <= r[k] <= 1.0 for k in ("before", "after", "unguided"))
    # A click bends the fan: measured 45% of the endpoints within 1 m after, 4% before, 13% unguided.
    mean = result["mean"]
    assert mean["after"] > max(mean["before"], mean["unguided"]) + 0.1, mean


def test_move_faraway_tiny_measures_plan_and_executed_speed(tmp_path):
    out = tmp_path / "mf.json"
    proc = _run_tiny("move_faraway.py", out)
    rows = json.loads(out.read_text())["rows"]
    assert list(rows) == ["unguided (defaults)", "defaults"] and "| defaults |" in proc.stdout
    unguided, guided = rows["unguided (defaults)"], rows["defaults"]
    for m in rows.values():
        assert 0.0 <= m["torn_share"] <= 1.0 and m["path"] > 0
    # asked to move far, the plans it follows are faster than the unguided ones (3.4 against 4.2 m/s on 20 episodes)
    assert guided["plan_speed_velocities"] > unguided["plan_speed_velocities"] + 0.3


def test_playground_realtime_tiny_runs_the_hopper_in_lockstep(tmp_path):
    out = tmp_path / "realtime.json"
    proc = _run_tiny("playground_realtime.py", out)
    result = json.loads(out.read_text())
    (row,) = result["rows"]
    assert row["preset"] == "faster" and not row["fell"] and "| faster |" in proc.stdout
    # every replan every `replan_every` steps: a run of N steps made about N / replan_every of them
    assert row["env_steps"] > 20 and abs(row["replans"] - row["env_steps"] / result["replan_every"]) <= 2
    assert 0 < row["real_time_factor"] <= 1.05 and 0 <= row["waiting_share"] < 1
    assert 0 < row["server_cores"] <= 2.5 and row["server_cpu_ms_per_step"] > 0 and row["page_cores"] >= 0


def test_playground_soak_tiny_stays_up_and_counts_what_it_served(tmp_path):
    out = tmp_path / "soak.json"
    proc = _run_tiny("playground_soak.py", out)
    r = json.loads(out.read_text())
    assert r["server_alive_at_end"] and r["server_answered_new_client"] and r["server_stopped_on_sigint"]
    assert sum(r["actions"].values()) > 5 and r["fans_received"] > 0 and not r["lost_connections"]
    assert r["server"]["sessions"] >= 2 and r["server"]["replans run"] > 0, r["server_log_tail"]
    assert "server stayed up: True" in proc.stdout


def test_devices_tiny_times_each_sampler_and_one_batched_call(tmp_path):
    out = tmp_path / "devices.json"
    proc = _run_tiny("devices.py", out)
    r = json.loads(out.read_text())
    assert {row["sampler"] for row in r["latency"]} == {"reference", "warm-ddim10"}
    assert all(row["p50_ms"] > 0 and row["device"] for row in r["latency"])
    b = r["batching"]
    assert b["callers"] == 8 and b["eight_calls_ms"] > 0 and b["one_batched_call_ms"] > 0
    assert "| cpu | reference |" in proc.stdout


def test_many_tabs_tiny_serves_both_modes_and_batches(tmp_path):
    out = tmp_path / "tabs.json"
    _run_tiny("many_tabs.py", out)
    batched, alone = json.loads(out.read_text())["rows"]
    assert batched["mode"] == "batched" and alone["mode"] == "one at a time"
    for row in (batched, alone):
        assert row["replans"] and row["replans"] > 2 and row["replan_p50_ms"] > 0, row["served"]
        assert not row["lost_connections"] and row["rss_peak_mb"] > 0
    # two tabs replanning together: no more network calls than the replans the batcher served
    assert 0 < batched["network_calls"] <= batched["batched_requests"], batched["served"]


def test_door_replay_tiny_replays_the_scripted_reach_through_the_shipped_executor(tmp_path):
    out = tmp_path / "replay.json"
    proc = _run_tiny("door_replay.py", out)
    rows = json.loads(out.read_text())["rows"]
    assert [r["waypoint"] for r in rows] == ["plan grid", "next state"] and "| plan grid |" in proc.stdout
    for r in rows:
        # the first 40 steps are the reach towards the lever: measured 0.02-0.03 rad off the recording
        assert r["episodes"] == 2 and r["steps"] == 40 and 0.0 < r["joint_error"] < 0.08, r


def test_door_tracking_tiny_compares_each_replans_plan_with_the_executed_hinge(tmp_path):
    out = tmp_path / "tracking.json"
    proc = _run_tiny("door_tracking.py", out)
    runs = json.loads(out.read_text())["runs"]
    assert [r["scale"] for r in runs] == [0.1, 0.0] and "| 0.1 | 32 |" in proc.stdout
    for run in runs:
        assert [r["step"] for r in run["rows"]] == [0, 32], run
        for r in run["rows"]:
            # the first 64 steps are the reach towards the lever: the door stays shut in plan and rollout
            assert abs(r["planned_ahead"]) < 0.2 and 0.0 <= r["executed_ahead"] < 0.1 and 0.0 <= r["gap"] < 0.2, r


def test_conv_kernels_times_each_kernel_and_names_the_samplers_pick(tmp_path):
    out = tmp_path / "kernels.json"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "conv_kernels.py"), "--checkpoints", "hopper-fast", "door"]
    proc = subprocess.run([*cmd, "--rows", "8", "--repeats", "1", "--json", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["planner"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["hopper-fast"]["pick"] == "ATen" and rows["door"]["pick"] == "oneDNN"  # 8 x 32 and 8 x 128 channels
    assert all(r[k] > 0 for r in rows.values() for k in ("onednn", "aten_forward", "aten"))
    assert "| hopper-fast (32) | 8 |" in proc.stdout
