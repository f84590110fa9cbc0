"""`--device`: every command that runs a network takes it; `cpu` runs end to end, a device that
is not there is refused in one line with exit 2 before anything runs."""

from __future__ import annotations

import json
import subprocess
import sys
from contextlib import contextmanager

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


@contextmanager
def meta_stands_in_for_a_gpu():
    """torch's `meta` device as a GPU that is not there: it refuses to mix with CPU tensors as
    CUDA does (0-dim CPU scalars allowed), and a copy back to the host gives zeros, so the host's
    part (selection, numpy) runs on. A tensor left on the CPU in the device part fails the test."""
    own_cpu, own_to = torch.Tensor.cpu, torch.Tensor.to

    def cpu(self, *args, **kwargs):
        return torch.zeros(self.shape, dtype=self.dtype) if self.is_meta else own_cpu(self, *args, **kwargs)

    def to(self, *args, **kwargs):
        device, dtype, *_ = torch._C._nn._parse_to(*args, **kwargs)
        if self.is_meta and device is not None and device.type == "cpu":
            return torch.zeros(self.shape, dtype=dtype or self.dtype)
        return own_to(self, *args, **kwargs)

    torch.Tensor.cpu, torch.Tensor.to = cpu, to
    try:
        yield torch.device("meta")
    finally:
        torch.Tensor.cpu, torch.Tensor.to = own_cpu, own_to


MAZE_SPECS = [
    "reach:x=1,y=1",
    "partial:x=2 ; speed:sign=1",
    "direction:dx=1,dy=-1,at=mean",
    "reach:x=2,y=3 ; avoid:circle,cx=2,cy=2,r=0.4 ; avoid:box,x0=1,y0=1,x1=2,y1=1.5",
    "follow:path=1 1|2 3",
    "expr:mean(x * 2 - y) ; maximize:vx",
    "above:x=1 ; below:y=3 ; path_length:sign=-1,every=4",
]
DEVICE_SPECS = {
    "maze2d-open": MAZE_SPECS,
    "maze2d-umaze": MAZE_SPECS[:1],  # a maze's corridors and walls
    "hopper": ["maximize:vx ; above:z=1.225,w=100", "expr:mean(z) - 0.1 * last(vx)"],
    "door": ["partial:hinge=1.0,tol=0.1", "below:hinge=0.05 ; reach:latch=0.5"],
}


@pytest.mark.parametrize("scene", list(DEVICE_SPECS))
def test_the_sampling_path_keeps_to_the_planners_device(scene):
    """Every kind of goal term, warm starts, DDPM and DDIM, batched requests, a maze's corridors and
    walls, the executor and the closed loop, on every world: nothing in them makes a tensor on the
    CPU and mixes it with the device's."""
    from dog_core.goals import parse_goal
    from dog_core.models.executor import load_executor
    from dog_core.planning.agent import Agent
    from dog_core.planning.guided import PlanRequest, SamplerSettings, sample_batch, sample_plans
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.worlds.registry import get_world

    world = get_world(scene)
    directory = world.scene.playground_checkpoint_dir
    dims = world.scene.state_dims
    specs = DEVICE_SPECS[scene]
    with meta_stands_in_for_a_gpu() as device:
        planner = DiffusionPlanner.load(directory, device=device)
        executor = load_executor(directory, device=device)
        start = world.start_state(None)
        batch = world.episodes(1, 0)
        history = torch.from_numpy(np.repeat(start[None], 5, axis=0))
        for method in ("ddim", "ddpm"):
            settings = SamplerSettings(samples=2, method=method, steps=2, scale=0.2, guide_schedule="sigma2")
            for spec in specs:
                goal = batch.ground_goal(parse_goal(spec, dims))  # a maze's corridors and walls
                plan = sample_plans(planner, goal, start, settings, seed=0, history=history)
                sample_plans(planner, goal, start, settings, seed=1, history=history, init=plan.plans + 0.01)
            requests = [PlanRequest(parse_goal(s, dims), start[None], seed=k) for k, s in enumerate(specs * 2)]
            assert len(sample_batch(planner, requests, settings)) == len(requests)
        action = executor.act(torch.from_numpy(start[None]), torch.from_numpy(start[None] + 0.01))
        assert action.device.type == "cpu" and action.shape == (1, len(world.scene.action_dims))
        agent = Agent(planner, executor, parse_goal(specs[0], dims), settings, world.agent_defaults())
        agent.config = agent.config.__class__(**{**agent.config.__dict__, "max_steps": 6, "replan_every": 3})
        agent.run(world.episodes(1, 0), seed=0)


@pytest.mark.parametrize("scene", ["maze2d-open", "door"])
def test_the_training_loss_keeps_to_the_models_device(scene):
    """The diffusion loss draws its steps and noise on the CPU (one batch for any device) and
    moves them to the model's, kinematic residuals included (the maze has them, the door not)."""
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.worlds.registry import get_world

    directory = get_world(scene).scene.playground_checkpoint_dir
    with meta_stands_in_for_a_gpu() as device:
        planner = DiffusionPlanner.load(directory, device=device)
        planner.model.train().requires_grad_(True)
        x0 = torch.zeros(4, planner.horizon, planner.state_dim, device=device)
        loss = planner.diffusion.loss(planner.model, x0, torch.Generator().manual_seed(0), rows=slice(2, 4))
        loss.backward()
        assert loss.device == device and next(planner.model.parameters()).grad.device == device
