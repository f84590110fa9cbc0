"""How far the door's executed hinge falls behind the plans it follows, replan by replan.

    python benchmarks/door_tracking.py [--scenario open-to-0.8] [--episodes 40] [--seed 3]
        [--scale S ...] [--checkpoint DIR] [--json OUT] [--tiny]

Runs a door scenario in closed loop with the world's defaults (the shipped planner and executor
unless `--checkpoint` names another directory with both), keeping every plan. At each replan it
compares the chosen plan's hinge one replan interval ahead (the plan step due then) with the hinge
the hand had reached by then, and reports the medians over the episodes: what the plans ask, what
was executed, and the gap. With `--scale 0` the plans are the unguided model's, ranked by the goal
(sample and rank), which says whether the gap comes from guidance or from execution.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np
import torch

from dog_core.evaluation.evaluate import scenario_agent_config
from dog_core.goals.goal import parse_goal
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.door.env import HINGE
from dog_core.worlds.registry import get_world


def tracking(world, planner, executor, scenario, episodes: int, seed: int, scale: float, max_steps: int) -> dict:
    """Per replan: the medians of the planned hinge one interval ahead, the executed one, their gap."""
    settings = replace(scenario.sampler(world.sampler_defaults()), scale=scale)
    base = replace(world.agent_defaults(), max_steps=max_steps)
    config = scenario_agent_config(scenario, base, world.scene.state_dims, ())
    agent = Agent(planner, executor, parse_goal(scenario.goal, planner.state_dims), settings, config)
    rollout = agent.run(world.episodes(episodes, seed), seed=seed, keep_plans=True)
    executed = rollout.states[:, :, HINGE]
    every, stride = config.replan_every, planner.stride
    rows = []
    for k, plan in enumerate(rollout.plans):
        t = k * every
        if t + every > max_steps:
            break
        asked = plan.best()[:, min(every // stride, plan.plans.shape[2] - 1), HINGE]
        got = executed[:, t + every]
        rows.append(
            {
                "step": t,
                "hinge_now": float(np.nanmedian(executed[:, t])),
                "planned_ahead": float(np.median(asked)),
                "executed_ahead": float(np.nanmedian(got)),
                "gap": float(np.nanmedian(np.abs(asked - got))),
            }
        )
    return {"scale": scale, "replan_every": every, "rows": rows, "hinge_end": float(np.nanmedian(executed[:, -1]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="open-to-0.8", choices=sorted(get_world("door").scenarios()))
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--scale", type=float, action="append", help="guidance scales (default: the world's, then 0)")
    parser.add_argument("--checkpoint", default=None, help="a directory holding a door planner and executor")
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="2 episodes of 64 steps (the test's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = get_world("door")
    scenario = world.scenarios()[args.scenario]
    directory = args.checkpoint or str(world.scene.checkpoint_dir)
    planner, executor = DiffusionPlanner.load(directory), load_executor(directory)
    episodes, max_steps = (2, 64) if args.tiny else (args.episodes, world.agent_defaults().max_steps)
    scales = args.scale or [world.sampler_defaults().scale, 0.0]
    runs = []
    print(f"{args.scenario} (`{scenario.goal}`), {episodes} episodes from reset seed {args.seed}, {directory}\n")
    print(
        "| scale | env step | hinge now | plan asks, one replan ahead | executed then | gap |\n|---|---|---|---|---|---|"
    )
    for scale in scales:
        run = tracking(world, planner, executor, scenario, episodes, args.seed, scale, max_steps)
        runs.append(run)
        for r in run["rows"]:
            print(
                f"| {scale:g} | {r['step']} | {r['hinge_now']:.2f} | {r['planned_ahead']:.2f} | "
                f"{r['executed_ahead']:.2f} | {r['gap']:.2f} |"
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"scenario": args.scenario, "episodes": episodes, "seed": args.seed, "runs": runs}, f, indent=2)


if __name__ == "__main__":
    main()
