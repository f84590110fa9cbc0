"""Sample the planner's plan distribution from the maze's centre, with no goal.

    python examples/01_sample_plans.py [--samples 32]

The planner is unconditional: it learned what futures look like in goal-free data, so its plans
fan out over the maze. Each plan is [horizon, state_dim] in physical units; plan step i lies
i * stride env steps ahead and step 0 is the start.
"""

import argparse

import numpy as np

from dog_core.goals import parse_goal
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_world

parser = argparse.ArgumentParser()
parser.add_argument("--samples", type=int, default=32)
args = parser.parse_args()

world = get_world("maze2d-open")
planner = DiffusionPlanner.load(world.scene.checkpoint_dir)
start = world.start_state(None)  # (x, y, vx, vy) = (3, 3, 0, 0)
settings = SamplerSettings(samples=args.samples, method="ddim", steps=10, scale=0.0)
plan = sample_plans(planner, parse_goal("", planner.state_dims), start, settings, seed=0)

ends = plan.plans[0, :, -1, :2]  # where each plan is after (horizon - 1) * stride env steps
print(f"{args.samples} plans of {planner.horizon} states ({', '.join(planner.state_dims)}), stride {planner.stride}")
print(f"endpoints: mean {np.round(ends.mean(0), 2)}, spread {np.round(ends.std(0), 2)} (the maze is 1..5 in x and y)")
print(f"sampled in {plan.seconds * 1000:.0f} ms")
