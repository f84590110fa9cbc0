"""Quality of a trained planner and executor: plausibility, walls, diversity, executor tracking.

    python benchmarks/plan_quality.py [--checkpoint assets/checkpoints/maze2d-open]
        [--dataset-id dog/maze2d-open-v0] [--samples 100] [--windows 200] [--json OUT]

- Plausibility: for consecutive plan states, the position change over one plan step (k env steps)
  against what the planned velocities imply (trapezoid: (v_i + v_{i+1}) / 2 * k * dt). The same
  number on windows of the dataset is the yardstick.
- Walls: the fraction of plan states whose position lies inside a wall cell (or, stricter, where
  the ball of radius 0.1 would overlap one).
- Diversity (the paper's "unintentional" panel): cells holding plan endpoints from the centre,
  as a fraction of the free cells the dataset reaches in one horizon from there.
- Executor: drive MuJoCo along dataset windows waypoint by waypoint (k env steps per waypoint,
  closed loop from the state actually reached); the mean position error at each waypoint, for
  the learned executor and the PD controller.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dog_core.data.loader import load_offline_dataset
from dog_core.data.windows import FlatEpisodes, PlannerWindows
from dog_core.models.executor import load_executor
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.maze import PointMazeEnv
from dog_core.worlds.maze.controller import PDController
from dog_core.worlds.maze.tracking import track_waypoints
from dog_core.worlds.registry import get_scene, get_world

DT = 0.01


def dynamics_error(traj: np.ndarray, stride: int) -> np.ndarray:
    """|Δp - (v_i + v_{i+1}) / 2 * stride * dt| for each consecutive pair, [B, H-1]."""
    dp = traj[:, 1:, :2] - traj[:, :-1, :2]
    implied = 0.5 * (traj[:, 1:, 2:4] + traj[:, :-1, 2:4]) * stride * DT
    return np.linalg.norm(dp - implied, axis=-1)


def wall_fractions(layout, traj: np.ndarray) -> tuple[float, float]:
    pts = traj[:, 1:, :2].reshape(-1, 2).astype(np.float64)
    inside = np.mean([not layout.is_free_point(x, y, 0.0) for x, y in pts])
    overlap = np.mean([not layout.is_free_point(x, y, 0.1) for x, y in pts])
    return float(inside), float(overlap)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="maze2d-open")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--dataset-id", default=None)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--windows", type=int, default=200)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    scene = get_scene(args.scene)
    ckpt = Path(args.checkpoint or scene.checkpoint_dir)
    planner = DiffusionPlanner.load(ckpt)
    executor = load_executor(ckpt)
    layout = get_world(args.scene).layout
    dataset = load_offline_dataset(args.dataset_id or planner.meta["dataset_id"])
    flat = FlatEpisodes.from_dataset(dataset)
    windows = PlannerWindows(flat, planner.horizon, planner.stride)
    rng = np.random.default_rng(0)
    data_windows = windows.sample(2000, rng)

    starts = {
        "centre": (3.0, 3.0),
        "corner (1,1)": (1.0, 1.0),
        "corner (5,5)": (5.0, 5.0),
        "edge (1,3)": (1.0, 3.0),
        "off-centre (2,4)": (2.0, 4.0),
    }
    results = {"checkpoint": str(ckpt), "samples": args.samples, "starts": {}}
    print(
        f"planner {ckpt} (H={planner.horizon}, stride={planner.stride}, {planner.meta['parameters']} params, "
        f"{planner.meta['train_steps']} steps), {args.samples} DDPM plans per start"
    )
    print(
        "| start | dynamics error (m) | plan states in walls | ball overlapping walls | endpoint cells | sample time |"
    )
    print("|---|---|---|---|---|---|")
    all_plans = []
    for name, start in starts.items():
        t0 = time.perf_counter()
        plans = planner.sample(start, n_samples=args.samples, seed=0)
        elapsed = time.perf_counter() - t0
        all_plans.append(plans)
        dyn = float(dynamics_error(plans, planner.stride).mean())
        inside, overlap = wall_fractions(layout, plans)
        end_cells = {layout.cell_of(float(x), float(y)) for x, y in plans[:, -1, :2]}
        results["starts"][name] = {
            "dynamics_error": dyn,
            "in_walls": inside,
            "ball_overlap": overlap,
            "endpoint_cells": len(end_cells),
            "seconds": elapsed,
        }
        print(
            f"| {name} | {dyn:.4f} | {100 * inside:.2f}% | {100 * overlap:.2f}% | {len(end_cells)} | {elapsed:.1f} s |"
        )
    plans = np.concatenate(all_plans)
    data_dyn = float(dynamics_error(data_windows, planner.stride).mean())
    plan_dyn = float(dynamics_error(plans, planner.stride).mean())
    inside, overlap = wall_fractions(layout, plans)
    d_inside, _ = wall_fractions(layout, data_windows[:500])
    print(
        f"\nplausibility: plans {plan_dyn:.4f} m vs dataset windows {data_dyn:.4f} m "
        f"(ratio {plan_dyn / data_dyn:.2f}); plan states in walls {100 * inside:.2f}% (dataset {100 * d_inside:.2f}%)"
    )

    # Diversity from the centre: cells the dataset reaches in one horizon from near (3, 3).
    centre = np.array(starts["centre"])
    near = np.linalg.norm(flat.states[windows.starts, :2] - centre, axis=1) < 0.3
    ends = flat.states[windows.starts[near] + (planner.horizon - 1) * planner.stride, :2]
    reachable = {layout.cell_of(float(x), float(y)) for x, y in ends} & set(layout.free_cells)
    centre_plans = all_plans[0]
    covered = {layout.cell_of(float(x), float(y)) for x, y in centre_plans[:, -1, :2]} & reachable
    coverage = len(covered) / len(reachable)
    print(
        f"diversity: endpoints from the centre cover {len(covered)}/{len(reachable)} reachable free cells "
        f"({100 * coverage:.0f}%; {near.sum()} dataset windows start within 0.3 of the centre)"
    )

    env = PointMazeEnv(layout)
    test_windows = windows.sample(args.windows, np.random.default_rng(1))
    err_learned = float(track_waypoints(env, test_windows, planner.stride, executor).mean())
    err_pd = float(track_waypoints(env, test_windows, planner.stride, PDController()).mean())
    print(
        f"executor: mean waypoint error {err_learned:.4f} m (learned, T_a={executor.config.max_delta}) vs "
        f"{err_pd:.4f} m (PD controller), over {args.windows} dataset windows x {planner.horizon - 1} waypoints"
    )
    results |= {
        "plausibility": {"plans": plan_dyn, "dataset": data_dyn, "ratio": plan_dyn / data_dyn},
        "in_walls": inside,
        "ball_overlap": overlap,
        "dataset_in_walls": d_inside,
        "diversity": {"covered": len(covered), "reachable": len(reachable), "fraction": coverage},
        "executor": {"learned": err_learned, "pd": err_pd},
    }
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
