"""`--device`: every command that runs a network takes it; `cpu` runs end to end, a device that
is not there is refused in one line with exit 2 before anything runs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from dog_core.cli import main

NO_CUDA = not torch.cuda.is_available()


def test_sample_and_evaluate_run_on_the_cpu(tmp_path):
    out = tmp_path / "plans.npz"
    assert (
        main(
            [
                "sample",
                "--goal",
                "reach:x=5,y=5",
                "--samples",
                "4",
                "--steps",
                "5",
                "--out",
                str(out),
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    assert np.load(out)["plans"].shape[0] == 4
    report = tmp_path / "eval.json"
    args = ["evaluate", "--scenario", "to-destination", "--episodes", "2", "--max-steps", "24", "--device", "cpu"]
    assert main(args + ["--json", str(report)]) == 0
    assert json.loads(report.read_text())


@pytest.mark.skipif(not NO_CUDA, reason="this machine has CUDA")
@pytest.mark.parametrize(
    "argv",
    [
        ["sample", "--out", "x.npz"],
        ["evaluate", "--scenario", "to-destination", "--episodes", "1"],
        ["bench", "--tiny"],
        ["rewards", "--levels", "medium", "--episodes", "1"],
        ["train", "--out", "never"],
    ],
    ids=lambda a: a[0],
)
def test_a_missing_gpu_is_refused_in_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv + ["--device", "cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --device cuda: no CUDA device is available here") and "\n" not in err, err
    assert not (tmp_path / "never").exists() and not (tmp_path / "x.npz").exists()


def test_launch_refuses_a_missing_device_in_one_line():
    out = subprocess.run(
        [sys.executable, "launch.py", "--device", "cuda:3" if NO_CUDA else "tpu", "--port", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and out.stderr.startswith("error: --device"), out.stderr
    assert out.stderr.strip().count("\n") == 0, out.stderr
