"""The numbered examples run as a newcomer would run them, and say what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str, *args: str, cwd=None) -> str:
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, timeout=300, cwd=cwd
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def test_every_example_is_short_and_numbered():
    files = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert files and all(re.match(r"\d\d_", f) for f in files)
    assert all(len((EXAMPLES / f).read_text().splitlines()) < 60 for f in files)


def test_01_samples_a_plan_distribution():
    out = run_example("01_sample_plans.py", "--samples", "8")
    assert "8 plans of 64 states (x, y, vx, vy), stride 2" in out


def test_02_guidance_brings_plans_to_the_target():
    out = run_example("02_guide_with_a_goal.py", "--samples", "16")
    shares = [int(m) for m in re.findall(r"within 0.5 of \(5, 5\):\s+(\d+)%", out)]
    assert len(shares) == 2 and shares[1] >= shares[0] + 30, out  # guided against unguided


@pytest.mark.parametrize("scene", ["maze2d-open", "hopper"])
def test_03_runs_the_closed_loop_and_records_it(scene, tmp_path):
    from conftest import read_rrd

    out = run_example(
        "03_closed_loop_with_recording.py",
        "--scene",
        scene,
        "--steps",
        "16",
        "--episodes",
        "1",
        "--out",
        str(tmp_path / "run.rrd"),
    )
    assert "recorded 1 episodes" in out
    rows, _, _ = read_rrd(tmp_path / "run.rrd")
    assert any(p.startswith("/action/") and n >= 1 for p, n in rows.items())
