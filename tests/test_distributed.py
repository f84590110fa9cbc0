"""Training on torch.distributed: torchrun with gloo on the CPU matches one process, and saves
the same kind of checkpoint.

Each torchrun rank draws the step's whole batch from the seed and trains on its half of the rows,
so the loss curve (the mean over the whole batch, all-reduced) must match a single process on that
batch to float-reduction tolerance; training on one half alone (what a wrong split, each rank
taking the same rows, amounts to) must not.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from dog_core.devices import resolve_device
from dog_core.errors import DogError
from dog_core.training.distributed import Placement

TINY = ["--scene", "maze2d-open", "--dataset-id", "test/ddp-v0", "--dim", "8", "--dim-mults", "1", "2"]
TINY += ["--horizon", "16", "--planner-steps", "30", "--executor-steps", "30", "--quiet", "--threads", "1"]
RTOL = 1e-4
"""Two ranks sum each gradient in another order than one process does; over 30 Adam steps the
losses then differ by ~1e-6 relative. Half the batch moves them by far more (asserted below)."""


@pytest.fixture(scope="module")
def ddp_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp")
    env = {**os.environ, "MINARI_DATASETS_PATH": str(root / "minari"), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "dog_core", "generate", "--scene", "maze2d-open", "--steps", "6000"]
    subprocess.run(cmd + ["--dataset-id", "test/ddp-v0", "--quiet"], env=env, check=True, capture_output=True)
    return root, env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "torch.distributed.run", *args, "-m", "dog_core", "train"]


def _losses(out, name="planner") -> np.ndarray:
    return np.array(json.loads((out / f"{name}.train.json").read_text())["losses"])


def _single(root, env, out, extra=()) -> None:
    cmd = [sys.executable, "-m", "dog_core", "train", *TINY, "--device", "cpu", "--out", str(out), *extra]
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=300)


def _single_run(root, env):
    """The one-process run the torchrun runs are held to (made once per module)."""
    single = root / "single"
    if not (single / "executor.train.json").exists():
        _single(root, env, single)
    return single


def test_two_process_torchrun_matches_one_process(ddp_env):
    root, env = ddp_env
    single, ddp = _single_run(root, env), root / "ddp"
    run = _torchrun(["--standalone", "--nproc_per_node", "2"])
    out = subprocess.run(
        run + [*TINY, "--device", "cpu", "--out", str(ddp)], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.count("planner: 30 steps") == 1, out.stdout  # rank 0 alone prints
    assert "x 2 processes" in out.stdout
    for name in ("planner", "executor"):
        one, two = _losses(single, name), _losses(ddp, name)
        assert len(one) == len(two) == 30
        np.testing.assert_allclose(two, one, rtol=RTOL, err_msg=name)
    # The same checkpoint format as one process: it loads and samples.
    from dog_core.planning.planner import DiffusionPlanner

    a, b = DiffusionPlanner.load(single), DiffusionPlanner.load(ddp)
    plans = b.sample((3.0, 3.0), n_samples=4, seed=7, method="ddim", steps=5)
    assert plans.shape == (4, 16, 4) and np.isfinite(plans).all()
    np.testing.assert_allclose(plans, a.sample((3.0, 3.0), n_samples=4, seed=7, method="ddim", steps=5), atol=1e-3)
    assert sorted(p.name for p in ddp.iterdir()) == sorted(p.name for p in single.iterdir())


def test_a_wrong_split_is_caught_by_the_tolerance(ddp_env, tmp_path, monkeypatch):
    """A rank that trains on the other's rows (both on rows 0..B/2) is one process on half the
    batch: its curve must leave the tolerance the test above holds the right split to."""
    from dog_core.cli import parse
    from dog_core.commands.train import configs
    from dog_core.training.train import train_planner
    from dog_core.worlds.registry import load_dataset

    root, env = ddp_env
    monkeypatch.setenv("MINARI_DATASETS_PATH", env["MINARI_DATASETS_PATH"])
    scene, dataset_id, planner_cfg, _, _ = configs(parse(["train", *TINY, "--out", str(tmp_path)]))
    dataset = load_dataset(dataset_id)
    whole = train_planner(scene, dataset, planner_cfg, tmp_path / "whole", progress=False)
    half = Placement(rank=0, world_size=2)  # rank 0's rows, and nothing from rank 1
    wrong = train_planner(scene, dataset, planner_cfg, tmp_path / "half", progress=False, placement=half)
    np.testing.assert_allclose(whole.losses, _losses(_single_run(root, env)), rtol=RTOL)
    diff = np.abs(np.array(wrong.losses) - np.array(whole.losses)) / np.abs(np.array(whole.losses))
    assert diff.max() > 100 * RTOL, diff.max()


def test_two_nodes_on_loopback_then_resumed(ddp_env):
    """`--nnodes 2` with c10d rendezvous on 127.0.0.1 (two torchrun agents, one process each) for
    20 steps; then a two-process run resumes it to 30: the curve is that of one process run and
    resumed the same way (the learning rate's cosine spans the steps asked for, so a run resumed to
    more steps is not an uninterrupted one)."""
    root, env = ddp_env
    out, port = root / "nodes", _free_port()
    rdzv = ["--nnodes", "2", "--nproc_per_node", "1", "--rdzv_backend", "c10d", "--rdzv_id", "dog-test"]
    rdzv += ["--rdzv_endpoint", f"127.0.0.1:{port}"]
    args = [*TINY, "--device", "cpu", "--out", str(out), "--planner-only", "--planner-steps", "20"]
    nodes = [
        subprocess.Popen(
            _torchrun(rdzv + ["--node_rank", str(k)]) + args,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in nodes]
    for p, (_, e) in zip(nodes, outputs):
        assert p.returncode == 0, e[-3000:]
    assert "x 2 processes" in "".join(o for o, _ in outputs)
    assert len(_losses(out)) == 20
    resume = _torchrun(["--standalone", "--nproc_per_node", "2"]) + args[:-1] + ["30"]
    done = subprocess.run(resume, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "resumed from 20" in done.stdout, done.stderr[-3000:]
    one = root / "one_resumed"
    _single(root, env, one, ["--planner-only", "--planner-steps", "20"])
    _single(root, env, one, ["--planner-only", "--planner-steps", "30"])
    np.testing.assert_allclose(_losses(out), _losses(one), rtol=RTOL)


def test_a_missing_device_is_refused_in_one_line(ddp_env):
    root, env = ddp_env
    import torch

    if not torch.cuda.is_available():
        with pytest.raises(DogError, match="no CUDA device"):
            resolve_device("cuda")
        cmd = [sys.executable, "-m", "dog_core", "train", *TINY, "--device", "cuda:0", "--out", str(root / "x")]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and out.stderr.strip().count("\n") == 0, out.stderr
        assert out.stderr.startswith("error: --device cuda:0: no CUDA device"), out.stderr
    with pytest.raises(DogError, match="unknown --device"):
        resolve_device("tpu")
    with pytest.raises(DogError, match="cuda:N"):
        resolve_device("cuda:x")
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(DogError, match="does not split evenly"):
        Placement(world_size=3).rows(128)
