"""Why move-faraway (`speed:sign=-1`) covers only 1.1-1.25x the unguided path at followable plans.

    python benchmarks/move_faraway.py [--episodes 20] [--json OUT] [--tiny]

Closed loop from the paper's start (3, 3) with the maze's defaults, one sampler or agent option
changed per row. For each row: the executed path and speed; the chosen plans' mean speed from
their velocity channels and from their positions; over the part of each plan the agent executes
before the next replan (6 plan steps), the plan's displacement speed beside the executed one; the
share of sampled plans that are torn (`dog_core.planning.selection.torn`). The last rows are the
old recipe (flat step 0.3, cold, lookahead 1), which met 1.5x with torn plans only.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from dog_core.goals import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_world

GOAL = "speed:sign=-1"
# (label, goal, sampler changes, agent changes)
ROWS: list[tuple[str, str, dict, dict]] = [
    ("unguided (defaults)", "", {}, {}),
    ("defaults", GOAL, {}, {}),
    ("cold replans", GOAL, {}, {"warm_start": False}),
    ("warm from 70% of the schedule", GOAL, {"warm_fraction": 0.7}, {}),
    ("warm from 70%, scale 0.3", GOAL, {"warm_fraction": 0.7, "scale": 0.3}, {}),
    ("scale 0.4", GOAL, {"scale": 0.4}, {}),
    ("sigma schedule", GOAL, {"guide_schedule": "sigma"}, {}),
    ("two guide iterations", GOAL, {"guide_iters": 2}, {}),
    ("lookahead 1", GOAL, {}, {"lookahead": 1}),
    ("old recipe: flat 0.3, cold", GOAL, {"guide_schedule": "flat", "scale": 0.3}, {"warm_start": False}),
    ("old recipe + lookahead 1", GOAL, {"guide_schedule": "flat", "scale": 0.3}, {"warm_start": False, "lookahead": 1}),
]


def measure(world, planner, executor, goal: str, sampler: dict, agent: dict, episodes: int) -> dict:
    settings = replace(world.sampler_defaults(), **sampler)
    config = replace(world.agent_defaults(), **agent)
    run = Agent(planner, executor, parse_goal(goal, planner.state_dims), settings, config)
    r = run.run(world.episodes(episodes, 0, None, ()), seed=0, keep_plans=True)
    xy = r.states[:, :, :2]
    path = np.nansum(np.linalg.norm(np.diff(xy, axis=1), axis=-1), axis=1)
    step_s = planner.stride * world.scene.dt
    k = config.replan_every // planner.stride
    chosen_v, chosen_pos, plan_disp, exec_disp, torn = [], [], [], [], []
    for n, p in enumerate(r.plans):
        b = p.best()
        chosen_v.append(np.linalg.norm(b[:, 1:, 2:4], axis=-1).mean())
        chosen_pos.append((np.linalg.norm(np.diff(b[:, :, :2], axis=1), axis=-1) / step_s).mean())
        plan_disp.append(np.linalg.norm(b[:, k, :2] - b[:, 0, :2], axis=-1).mean() / (k * step_s))
        t = n * config.replan_every
        if t + config.replan_every < xy.shape[1]:
            moved = np.linalg.norm(xy[:, t + config.replan_every] - xy[:, t], axis=-1)
            exec_disp.append(np.nanmean(moved) / (config.replan_every * world.scene.dt))
        torn.append(1.0 - p.followable.mean())
    return {
        "path": float(path.mean()),
        "speed": float(path.mean() / (config.max_steps * world.scene.dt)),
        "plan_speed_velocities": float(np.mean(chosen_v)),
        "plan_speed_positions": float(np.mean(chosen_pos)),
        "plan_displacement_speed": float(np.mean(plan_disp)),
        "executed_displacement_speed": float(np.nanmean(exec_disp)),
        "torn_share": float(np.mean(torn)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--rows", type=int, default=len(ROWS), help="run only the first N rows")
    ap.add_argument("--json", default=None)
    ap.add_argument("--tiny", action="store_true", help="the first two rows, 2 episodes each (smoke test)")
    args = ap.parse_args()
    if args.tiny:
        args.episodes, args.rows = 2, 2
    world = get_world("maze2d-open")
    d = world.scene.checkpoint_dir
    planner, executor = DiffusionPlanner.load(d), load_executor(d)
    print(
        "| row | path (x unguided) | executed m/s | chosen plan m/s: velocities / positions "
        "| executed part: plan / executed m/s | torn plans |\n|---|---|---|---|---|---|"
    )
    out, base = {}, None
    for label, goal, sampler, agent in ROWS[: args.rows]:
        m = measure(world, planner, executor, goal, sampler, agent, args.episodes)
        base = base or m["path"]
        out[label] = m
        print(
            f"| {label} | {m['path']:.2f} ({m['path'] / base:.2f}x) | {m['speed']:.2f} | "
            f"{m['plan_speed_velocities']:.2f} / {m['plan_speed_positions']:.2f} | "
            f"{m['plan_displacement_speed']:.2f} / {m['executed_displacement_speed']:.2f} | "
            f"{100 * m['torn_share']:.0f}% |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"episodes": args.episodes, "goal": GOAL, "rows": out}, f, indent=1)


if __name__ == "__main__":
    main()
