"""Where the networks run: replan latency and training speed on every device this machine has,
and what one batched call for several callers costs against one call each.

    python benchmarks/devices.py [--replans 20] [--train-steps 60] [--json OUT] [--tiny]

For each device (the CPU, and CUDA when torch sees a GPU): per-replan wall time of 64 plans x
horizon 64 on the open maze's fast planner (the playground's), closed loop, for the paper-faithful reference
(DDPM 100, gradient through the model) and the fast sampler `evaluate` uses (warm DDIM 10 at
half the schedule); then the planner's training steps/s at its shipped size (batch 128) and the
time its 12,000 steps would take. Then, on the first device, eight callers of 8 plans each
(the playground's tabs): one `sample_batch` call against eight `sample_plans` calls in a row.
Run it on a machine with a GPU to fill the GPU rows; docs/scaling.md has this machine's.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from dog_core.devices import resolve_device
from dog_core.evaluation.bench import default_configs, replan_latencies
from dog_core.goals import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.guided import PlanRequest, sample_batch, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.training.distributed import Placement
from dog_core.training.train import scene_defaults, train_planner
from dog_core.worlds.registry import get_world, load_dataset


def devices() -> list[torch.device]:
    return [torch.device("cpu")] + ([resolve_device("cuda")] if torch.cuda.is_available() else [])


def latency_rows(world, device, replans: int, samples: int = 64) -> list[dict]:
    directory = world.scene.playground_checkpoint_dir  # the fast planner, as `bench` is run in the README
    planner = DiffusionPlanner.load(directory, device=device)
    executor = load_executor(directory, device=device)
    configs = {c.name: c for c in default_configs(samples)}
    rows = []
    for name in ("reference", "warm-ddim10"):
        n = max(3, replans // 4) if name == "reference" else replans
        lat = replan_latencies(world, planner, executor, configs[name], n)
        rows.append({"device": str(device), "sampler": name, "replans": len(lat), "samples": samples,
                     "p50_ms": float(np.percentile(lat, 50)), "p95_ms": float(np.percentile(lat, 95))})  # fmt: skip
    return rows


def training_row(world, device, steps: int, tmp: Path) -> dict:
    planner_cfg, _ = scene_defaults(world.scene)
    full_steps = planner_cfg.loop.steps
    cfg = replace(planner_cfg, loop=replace(planner_cfg.loop, steps=steps, save_every=10**9))
    dataset = load_dataset(world.scene.default_dataset_id)
    warm = replace(cfg, loop=replace(cfg.loop, steps=5))
    train_planner(world.scene, dataset, warm, tmp / f"warm-{device.type}", progress=False, placement=Placement(device))
    t0 = time.perf_counter()
    train_planner(world.scene, dataset, cfg, tmp / f"run-{device.type}", progress=False, placement=Placement(device))
    sps = steps / (time.perf_counter() - t0)
    return {"device": str(device), "steps_per_s": sps, "batch": cfg.loop.batch_size,
            "minutes_for_shipped_steps": full_steps / sps / 60, "shipped_steps": full_steps}  # fmt: skip


def batching_row(world, device, repeats: int) -> dict:
    planner = DiffusionPlanner.load(world.scene.playground_checkpoint_dir, device=device)
    settings = replace(world.sampler_defaults(), samples=8)
    rng = np.random.default_rng(0)
    dims = planner.state_dims
    requests = [
        PlanRequest(parse_goal(f"reach:x={x:.2f},y={y:.2f}", dims), np.array([[a, b, 0.0, 0.0]]), seed=k)
        for k, (x, y, a, b) in enumerate(rng.uniform(0.8, 5.2, (8, 4)))
    ]
    one_by_one, together = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for r in requests:
            sample_plans(planner, r.goal, r.starts, settings, seed=r.seed)
        one_by_one.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sample_batch(planner, requests, settings)
        together.append(time.perf_counter() - t0)
    a, b = float(np.median(one_by_one)) * 1000, float(np.median(together)) * 1000
    return {"device": str(device), "callers": len(requests), "plans_each": 8, "sampler": settings.describe(),
            "eight_calls_ms": a, "one_batched_call_ms": b, "ratio": a / b}  # fmt: skip


def main() -> None:
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replans", type=int, default=20)
    parser.add_argument("--train-steps", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="a seconds-long smoke run (the test suite's)")
    args = parser.parse_args()
    replans, steps, repeats = (4, 3, 1) if args.tiny else (args.replans, args.train_steps, args.repeats)
    samples = 8 if args.tiny else 64  # the reference's 64 x the full chain was most of the smoke run
    world = get_world("maze2d-open")
    report: dict = {"torch": torch.__version__, "threads": torch.get_num_threads(), "latency": [], "training": []}
    with tempfile.TemporaryDirectory() as tmp:
        for device in devices():
            report["latency"] += latency_rows(world, device, replans, samples)
            if not args.tiny:
                report["training"].append(training_row(world, device, steps, Path(tmp)))
    report["batching"] = batching_row(world, devices()[-1], repeats)
    print(f"| device | sampler ({samples} plans x H 64) | replans | p50 ms | p95 ms |\n|---|---|---|---|---|")
    for r in report["latency"]:
        print(f"| {r['device']} | {r['sampler']} | {r['replans']} | {r['p50_ms']:.0f} | {r['p95_ms']:.0f} |")
    if report["training"]:
        print("\n| device | planner training steps/s (batch 128) | 12k steps would take |\n|---|---|---|")
        for r in report["training"]:
            print(f"| {r['device']} | {r['steps_per_s']:.2f} | {r['minutes_for_shipped_steps']:.0f} min |")
    b = report["batching"]
    print(f"\n8 callers x 8 plans on {b['device']}: 8 calls {b['eight_calls_ms']:.0f} ms, one batched call "
          f"{b['one_batched_call_ms']:.0f} ms ({b['ratio']:.1f}x)")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
