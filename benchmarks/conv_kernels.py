"""One guided reverse step on oneDNN's convolutions against ATen's, per planner and batch size.

    python benchmarks/conv_kernels.py [--checkpoints hopper-fast walker2d-fast ...] [--rows 8 16]
        [--repeats 3] [--json OUT]

A guided step through the model is the network's forward and its backward to the input (`x0_hat`
at t = 50 on random plans). Each is timed with torch's default kernels for a CPU convolution
(oneDNN), with ATen's forward and oneDNN's backward, and with ATen's for both (one torch
thread; the median of 8 calls, the best of `--repeats` rounds). The sampler picks ATen's where
rows x the widest channel count is at most `SMALL_WORK` (`dog_core/models/conv_kernels.py`); the
table says where that holds.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.models.conv_kernels import SMALL_WORK
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import ASSETS

KERNELS = {"onednn": (True, True), "aten_forward": (False, True), "aten": (False, False)}
"""Per column: whether oneDNN runs the forward, and whether it runs the backward."""


def step_ms(planner: DiffusionPlanner, rows: int, forward_onednn: bool, backward_onednn: bool, calls: int = 8) -> float:
    x = torch.randn(rows, planner.horizon, planner.state_dim)
    times = []
    try:
        for _ in range(calls + 2):
            x_in = x.clone().requires_grad_(True)
            t0 = time.perf_counter()
            torch.backends.mkldnn.enabled = forward_onednn
            y = planner.diffusion.x0_hat(planner.model, x_in, 50, known=1)
            torch.backends.mkldnn.enabled = backward_onednn
            y.sum().backward()
            times.append(time.perf_counter() - t0)
    finally:
        torch.backends.mkldnn.enabled = True
    return 1000 * float(np.median(times[2:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--checkpoints", nargs="+", default=["hopper-fast", "walker2d-fast", "maze2d-open-fast", "hopper", "door"]
    )
    parser.add_argument("--rows", nargs="+", type=int, default=[8, 16])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows_out = []
    print("| planner (widest channels) | rows | oneDNN ms | ATen forward, oneDNN backward | ATen | sampler's pick |")
    print("|---|---|---|---|---|---|")
    for name in args.checkpoints:
        directory = Path(name) if Path(name).is_dir() else ASSETS / "checkpoints" / name
        try:
            planner = DiffusionPlanner.load(directory)
        except DogError as e:
            parser.error(str(e))
        widest = planner.model.config.widest
        for rows in args.rows:
            best = {k: min(step_ms(planner, rows, *v) for _ in range(args.repeats)) for k, v in KERNELS.items()}
            pick = "ATen" if rows * widest <= SMALL_WORK else "oneDNN"
            rows_out.append({"planner": directory.name, "widest": widest, "rows": rows, "pick": pick, **best})
            print(
                f"| {directory.name} ({widest}) | {rows} | {best['onednn']:.1f} | {best['aten_forward']:.1f} | "
                f"{best['aten']:.1f} | {pick} |",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps({"small_work": SMALL_WORK, "rows": rows_out}, indent=2))


if __name__ == "__main__":
    main()
