"""What each guided-sampling option does to the plans: one option varied at a time from a base.

    python benchmarks/guidance_options.py [--samples 64] [--seeds 5] [--closed-loop 0] [--json OUT]

Open loop, from the paper's start (3, 3), on the scenarios with a target (to-destination,
zero-shot, hybrid): for each configuration and scenario, `seeds` batches of `samples` plans.
- plans ok: the share of all plans that come within 0.5 of the target at some step without any
  plan state inside an obstacle grown by the ball's radius (0.1); the chosen (lowest-energy)
  plan's rate is `chosen ok`.
- latency: the median wall time of one `sample_plans` call (request to distribution ready).
With `--closed-loop N`, each configuration also runs N closed-loop zero-shot episodes
(`evaluate_scenario`, 8 plans per episode): success without contact, and contact.

The base is the maze's default sampler (`MazeWorld.sampler_defaults`: DDIM 10, gradient through
the model, unit-normalised, the sigma^2 guidance schedule); each row changes one
`SamplerSettings` field.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from dog_core.evaluation.evaluate import evaluate_scenario
from dog_core.goals import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.agent import AgentConfig
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.shapes import parse_shape
from dog_core.worlds.maze.scenarios import PAPER_START, SCENARIOS
from dog_core.worlds.registry import get_scene, get_world

SCENARIO_NAMES = ("to-destination", "zero-shot", "hybrid")
BALL_RADIUS = 0.1

# (row name, fields changed from the base); scale entries multiply the base's scale.
VARIANTS: tuple[tuple[str, dict], ...] = (
    ("base: the maze's default sampler", {}),
    ("guide_schedule flat (the paper's), scale x0.5", {"guide_schedule": "flat", "scale_x": 0.5}),
    ("guide_schedule sigma", {"guide_schedule": "sigma"}),
    ("unguided (scale 0)", {"scale_x": 0.0}),
    ("scale x0.3", {"scale_x": 0.3}),
    ("scale x3", {"scale_x": 3.0}),
    ("grad_norm raw", {"grad_norm": "raw"}),
    ("grad_norm clip 0.1", {"grad_norm": "clip", "clip": 0.1}),
    ("guide_fraction 0.5", {"guide_fraction": 0.5}),
    ("guide_fraction 0.2", {"guide_fraction": 0.2}),
    ("guide_iters 2", {"guide_iters": 2}),
    ("guide_iters 4", {"guide_iters": 4}),
    ("through_model off (x0_hat grad)", {"through_model": False}),
    ("ddim 5", {"steps": 5}),
    ("ddim 20", {"steps": 20}),
    ("ddpm 100 (scale /10)", {"method": "ddpm", "steps": 100, "scale_x": 0.1}),
)


def plan_success(plans: np.ndarray, target: tuple[float, float], obstacles: list) -> np.ndarray:
    """Per plan [..., H, D]: reaches within 0.5 of `target` at some step and never enters an obstacle."""
    xy = plans[..., 1:, :2].astype(np.float64)
    reached = (np.linalg.norm(xy - np.array(target), axis=-1) < 0.5).any(axis=-1)
    clear = np.ones(reached.shape, dtype=bool)
    for shape in obstacles:
        dist = np.vectorize(shape.distance)(xy[..., 0], xy[..., 1])
        clear &= (dist > BALL_RADIUS).all(axis=-1)
    return reached & clear


def settings_for(base: SamplerSettings, changes: dict) -> SamplerSettings:
    changes = dict(changes)
    scale = base.scale * changes.pop("scale_x", 1.0)
    return replace(base, scale=scale, **changes)


def run(
    planner: DiffusionPlanner,
    samples: int,
    seeds: int,
    closed_loop: int,
    executor=None,
    variants=VARIANTS,
    max_steps: int = 400,
) -> list[dict]:
    """One row per variant: per scenario, plans ok / chosen ok / latency (and closed loop)."""
    world = get_world("maze2d-open")
    base = replace(world.sampler_defaults(), samples=samples)
    start = np.array([*PAPER_START, 0.0, 0.0], dtype=np.float32)
    rows = []
    for name, changes in variants:
        row: dict = {"variant": name, "changes": changes, "scenarios": {}}
        for sc_name in SCENARIO_NAMES:
            sc = SCENARIOS[sc_name]
            goal = parse_goal(sc.goal, planner.state_dims)
            obstacles = [parse_shape(o) for o in sc.obstacles]
            settings = settings_for(base, changes)
            ok, chosen_ok, seconds = [], [], []
            for seed in range(seeds):
                t0 = time.perf_counter()
                plan = sample_plans(planner, goal, start, settings, seed=seed)
                seconds.append(time.perf_counter() - t0)
                hit = plan_success(plan.plans[0], sc.target, obstacles)
                ok.append(hit.mean())
                chosen_ok.append(float(hit[plan.chosen[0]]))
            row["scenarios"][sc_name] = {
                "plans_ok": float(np.mean(ok)),
                "chosen_ok": float(np.mean(chosen_ok)),
                "p50_ms": float(np.median(seconds) * 1000),
            }
        if closed_loop:
            sc = SCENARIOS["zero-shot"]
            settings = replace(settings_for(base, changes), samples=8)
            cfg = AgentConfig(replan_every=12, max_steps=max_steps)
            res = evaluate_scenario(world, planner, executor, sc, closed_loop, settings, cfg)
            row["closed_loop_zero_shot"] = {
                "episodes": closed_loop,
                "success": res.metrics["success_rate"],
                "contact": res.metrics["obstacle_contact_rate"],
            }
        rows.append(row)
        print(_row_text(row), flush=True)
    return rows


def _row_text(row: dict) -> str:
    cells = [
        f"{s['plans_ok'] * 100:.0f}% / {s['chosen_ok'] * 100:.0f}% / {s['p50_ms']:.0f}"
        for s in row["scenarios"].values()
    ]
    loop = row.get("closed_loop_zero_shot")
    if loop is not None:
        cells.append(f"{loop['success'] * 100:.0f}% ({loop['contact'] * 100:.0f}% contact)")
    return f"| {row['variant']} | " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--closed-loop", type=int, default=0, help="zero-shot episodes per variant (0: none)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="the test suite's seconds-long run: 3 variants")
    args = parser.parse_args()
    variants, max_steps = VARIANTS, 400
    if args.tiny:
        args.samples, args.seeds, args.closed_loop = 16, 1, 2
        tiny = ("base", "unguided", "guide_iters 2")
        variants, max_steps = tuple(v for v in VARIANTS if v[0].startswith(tiny)), 30
    scene = get_scene("maze2d-open")
    ckpt = Path(args.checkpoint or scene.checkpoint_dir)
    planner = DiffusionPlanner.load(ckpt)
    executor = load_executor(ckpt) if args.closed_loop else None
    header = " | ".join(f"{s}: plans ok / chosen ok / p50 ms" for s in SCENARIO_NAMES)
    loop = " | closed-loop zero-shot" if args.closed_loop else ""
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {args.samples} plans x {args.seeds} seeds")
    print(f"| variant | {header}{loop} |")
    print("|---" * (len(SCENARIO_NAMES) + 1 + bool(args.closed_loop)) + "|")
    rows = run(planner, args.samples, args.seeds, args.closed_loop, executor, variants, max_steps)
    if args.json:
        Path(args.json).write_text(json.dumps({"samples": args.samples, "seeds": args.seeds, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
