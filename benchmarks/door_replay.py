"""How well a door executor replays the scripted hand's own openings: the ceiling of any plan.

    python benchmarks/door_replay.py [--checkpoint DIR ...] [--episodes 30] [--json OUT] [--tiny]

Each `open` episode of the planner's data (the dataset's own reset seeds, re-recorded with
`record_episode`, so no dataset need be on disk) is run again from its reset with the executor
alone, its waypoint at step t the recorded state on the plan grid (the plan step due, as a plan's
waypoints are: 1-4 env steps ahead) or the next recorded state. A plan can do no better than its
executor does when handed the data itself. Reports, per checkpoint and waypoint mode, the share
of episodes the hand opened (hinge >= 1.35 at the end) beside the scripted hand's own share, and
the mean joint error against the recording.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from dog_core.models.executor import load_executor
from dog_core.worlds.door.datasets import LEVELS, DoorGenerateConfig, episode_seeds, record_episode
from dog_core.worlds.door.env import HINGE, OPEN_AT, make_door_env
from dog_core.worlds.door.episodes import DoorEpisodes
from dog_core.worlds.registry import get_world

MODES = ("plan grid", "next state")


def open_episodes(n: int, steps: int) -> list[dict]:
    """The first n `open` episodes of the planner's data (its generator's seeds), `steps` long."""
    out = []
    for seed in episode_seeds(DoorGenerateConfig()):
        ep = record_episode(int(seed), LEVELS["planner"][1])
        if ep["behaviour"] == "open":
            ep["observations"] = ep["observations"][: steps + 1]
            out.append(ep)
        if len(out) == n:
            break
    return out


def replay(executor, env, ep: dict, mode: str, stride: int) -> tuple[float, float]:
    """(the executed hinge at the end, mean joint error) of one recorded episode replayed."""
    data = ep["observations"]
    last = len(data) - 1
    batch = DoorEpisodes(env, [ep["seed"]])
    errors = []
    for t in range(last):
        due = min(last, stride * (t // stride) + stride) if mode == "plan grid" else t + 1
        state = torch.from_numpy(batch.observe())
        action = executor.act(state, torch.from_numpy(data[due][None].astype(np.float32)))[0]
        batch.step(0, action.numpy().astype(np.float64))
        errors.append(float(np.abs(batch.observe()[0, :27] - data[t + 1, :27]).mean()))
    return float(batch.observe()[0, HINGE]), float(np.mean(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", action="append", help="executor directories (default: the shipped door's)")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="2 episodes of 40 steps (the test's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    scene = get_world("door").scene
    checkpoints = args.checkpoint or [str(scene.checkpoint_dir)]
    n, steps = (2, 40) if args.tiny else (args.episodes, 200)
    episodes = open_episodes(n, steps)
    env = make_door_env()
    data_open = float(np.mean([ep["observations"][-1, HINGE] >= OPEN_AT for ep in episodes]))
    rows = []
    print(f"{len(episodes)} scripted `open` episodes of {steps} steps; the scripted hand opened {data_open:.0%}\n")
    print("| executor | waypoint | opened | hinge at the end | joint error (rad) |\n|---|---|---|---|---|")
    for directory in checkpoints:
        executor = load_executor(directory)
        for mode in MODES:
            ends, errors = zip(*(replay(executor, env, ep, mode, scene.plan_stride) for ep in episodes))
            row = {
                "checkpoint": directory,
                "waypoint": mode,
                "opened": float(np.mean(np.array(ends) >= OPEN_AT)),
                "data_opened": data_open,
                "hinge_end": float(np.mean(ends)),
                "joint_error": float(np.mean(errors)),
                "episodes": len(episodes),
                "steps": steps,
            }
            rows.append(row)
            print(f"| {directory} | {mode} | {row['opened']:.0%} | {row['hinge_end']:.2f} | {row['joint_error']:.3f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
