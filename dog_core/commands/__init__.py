"""The `python -m dog_core` commands: one module each, a typed dataclass of flags and a `run`."""

from __future__ import annotations

from dog_core.commands import bench, evaluate, generate, goal, rewards, sample, train

COMMANDS = {
    "generate": (generate.Generate, generate.run),
    "train": (train.Train, train.run),
    "sample": (sample.Sample, sample.run),
    "evaluate": (evaluate.Evaluate, evaluate.run),
    "rewards": (rewards.Rewards, rewards.run),
    "bench": (bench.Bench, bench.run),
    "goal": (goal.GoalFromText, goal.run),
}
