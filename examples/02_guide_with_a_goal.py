"""Steer the same planner with a goal typed as text, with no retraining.

    python examples/02_guide_with_a_goal.py [--goal "reach:x=5,y=5,at=any"]

The goal's energy is differentiated through the denoiser at every reverse step (the paper's
training-free guidance); the plan distribution bends towards low energy. Compare the share of
plan endpoints near (5, 5) with and without guidance.
"""

import argparse

import numpy as np

from dog_core.goals import parse_goal
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.registry import get_world

parser = argparse.ArgumentParser()
parser.add_argument("--goal", default="reach:x=5,y=5,at=any")
parser.add_argument("--samples", type=int, default=32)
args = parser.parse_args()

world = get_world("maze2d-open")
planner = DiffusionPlanner.load(world.scene.checkpoint_dir)
goal = parse_goal(args.goal, planner.state_dims)  # checked: an unknown term or dim is a one-line error
start = world.start_state(None)
for scale in (0.0, 0.1):
    settings = SamplerSettings(samples=args.samples, method="ddim", steps=10, scale=scale)
    plan = sample_plans(planner, goal, start, settings, seed=0)
    closest = np.linalg.norm(plan.plans[0, :, :, :2] - np.array([5.0, 5.0]), axis=-1).min(axis=1)
    print(
        f"scale {scale:.1f}: energy median {np.median(plan.energy[0]):8.3f}, "
        f"plans passing within 0.5 of (5, 5): {100 * np.mean(closest < 0.5):3.0f}%"
    )
