"""Run the closed loop (the paper's Algorithm 1) in MuJoCo and record it to rerun.

    python examples/03_closed_loop_with_recording.py [--scene hopper] [--steps 60] [--out run.rrd]

The agent replans every few env steps from where it is, hands the executor the plan's next
waypoint, and steps the physics; the recorder is an observer of the loop. Open the file with
`rerun run.rrd`. Works for every world, with its first scenario that has a goal: the maze goes
to (5, 5), the hopper runs faster.
"""

import argparse
from dataclasses import replace

from dog_core.evaluation.evaluate import evaluate_scenario
from dog_core.models.executor import load_executor
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_world

parser = argparse.ArgumentParser()
parser.add_argument("--scene", default="maze2d-open")
parser.add_argument("--steps", type=int, default=60)
parser.add_argument("--episodes", type=int, default=2)
parser.add_argument("--out", default="run.rrd")
args = parser.parse_args()

world = get_world(args.scene)
directory = world.scene.checkpoint_dir
planner, executor = DiffusionPlanner.load(directory), load_executor(directory)
scenario = next(sc for sc in world.scenarios().values() if sc.goal)
settings = world.sampler_defaults()  # every goal, named or typed, runs with the world's defaults
config = replace(world.agent_defaults(), max_steps=args.steps)

recorder = world.recorder(args.out, planner.checkpoint_id, f"example: {scenario.name}")
result = evaluate_scenario(world, planner, executor, scenario, args.episodes, settings, config, recorder=recorder)
recorder.close()
print(f"{scenario.name}: {world.summary_line(result.metrics)}")
print(
    f"recorded {args.episodes} episodes of up to {args.steps} env steps to {args.out} (open it with: rerun {args.out})"
)
