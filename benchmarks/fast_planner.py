"""A maze's fast playground planner against its default one, side by side in one run.

    python benchmarks/fast_planner.py [--scene maze2d-open] [--episodes 100] [--json OUT] [--tiny]

Per checkpoint (the scene's default `assets/checkpoints/<scene>` and fast
`assets/checkpoints/<scene>-fast`, or `--checkpoints A B ...`): its U-Net, one guided step's
network cost (forward + backward to the input, 64 plans x the scene's horizon, what a step
through the model costs), the latency of one warm 64-plan replan from the scene's start towards
the goal of its last bench scenario (the open maze's zero-shot; a D4RL maze's to-destination;
evaluate's sampler: DDIM 10 through the model, re-noised to each `--warm-fractions` of the
schedule), and the closed-loop success of `--episodes` episodes of each bench scenario with that
sampler (8 plans per episode, as `evaluate` and `bench`).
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
from dog_core.planning.guided import sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_scene, get_world


def step_cost_ms(planner: DiffusionPlanner, samples: int, repeats: int) -> float:
    """Median wall time of one network forward + backward to its input (a guided step's network part)."""
    x = torch.randn(samples, planner.horizon, planner.state_dim)

    def once() -> float:
        t0 = time.perf_counter()
        x_in = x.clone().requires_grad_(True)
        out = planner.diffusion.x0_hat(planner.model, x_in, 500)
        torch.autograd.grad(out.square().sum(), x_in)
        return time.perf_counter() - t0

    once()
    return 1000 * float(np.median([once() for _ in range(repeats)]))


def measure(scene: str, directory: str, episodes: int, fractions: list[float], samples: int, repeats: int) -> dict:
    world = get_world(scene)
    planner, executor = DiffusionPlanner.load(directory), load_executor(directory)
    scenarios = [world.scenarios()[n] for n in world.bench_scenarios]
    batch = world.episodes(1, 0)  # the goal as episodes get it (through the maze's corridors where it has walls)
    goal = batch.ground_goal(parse_goal(scenarios[-1].goal, planner.state_dims))
    batch.close()
    start = world.start_state(None).astype(np.float32)
    cold = replace(world.sampler_defaults(), samples=samples)
    init = sample_plans(planner, goal, start, cold, seed=0).plans
    row = {
        "checkpoint": directory,
        "unet": planner.meta["unet"],
        "parameters": planner.meta.get("parameters"),
        "step_ms": step_cost_ms(planner, samples, repeats),
        "fractions": {},
    }
    for f in fractions:
        warm = replace(cold, warm_fraction=f)
        times = [sample_plans(planner, goal, start, warm, seed=i, init=init).seconds for i in range(repeats + 1)]
        cell = {"warm_replan_ms": 1000 * float(np.median(times[1:]))}
        for s in scenarios:
            settings = replace(world.sampler_defaults(), warm_fraction=f)
            agent = replace(world.agent_defaults(), warm_start=True)
            out = evaluate_scenario(world, planner, executor, s, episodes, settings, agent)
            cell[s.name] = out.metrics["success_rate"]
        row["fractions"][str(f)] = cell
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="maze2d-open", help="a maze scene: its planners and bench scenarios")
    parser.add_argument("--checkpoints", nargs="+", default=None, help="default: the scene's default and fast ones")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--warm-fractions", type=float, nargs="+", default=[0.5, 0.3])
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="a seconds-long run (the test suite's)")
    args = parser.parse_args()
    scene = get_scene(args.scene)
    checkpoints = args.checkpoints or [str(scene.checkpoint_dir), str(scene.playground_checkpoint_dir)]
    samples, repeats = (8, 2) if args.tiny else (64, 10)
    episodes = 2 if args.tiny else args.episodes
    fractions = args.warm_fractions[:1] if args.tiny else args.warm_fractions
    rows = [measure(args.scene, d, episodes, fractions, samples, repeats) for d in checkpoints]
    names = get_world(args.scene).bench_scenarios
    print(
        f"{args.scene}: {samples} plans x horizon {scene.plan_horizon}, {torch.get_num_threads()} torch threads; "
        f"{episodes} episodes per cell"
    )
    print()
    print("| checkpoint | U-Net | params | step ms | warm | replan ms | " + " | ".join(names) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(names))
    for r in rows:
        u = r["unet"]
        net = f"dim {u['dim']}, mults {tuple(u['dim_mults'])}, {u.get('activation', 'mish')}"
        for f, c in r["fractions"].items():
            rates = " | ".join(f"{100 * c[n]:.0f}%" for n in names)
            print(
                f"| {Path(r['checkpoint']).name} | {net} | {r['parameters']:,} | {r['step_ms']:.1f} | {f} | "
                f"{c['warm_replan_ms']:.0f} | {rates} |"
            )
    if args.json:
        payload = {"scene": args.scene, "samples": samples, "episodes": episodes, "rows": rows}
        Path(args.json).write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
