"""Why the hopper's height goals move the executed height the wrong way: closed-loop variants.

    python benchmarks/hopper_height.py [--checkpoint DIR] [--episodes 6] [--max-steps 500] [--json OUT]

Each row runs `episodes` closed-loop episodes from the standing start (the scenarios' start,
`evaluate_scenario`) with one height goal, scale and replanning interval, and prints the
mean forward speed, mean torso height (with its std over the episodes) and falls. A row's goal is
any goal spec: `expr:-mean(z[:8])` scores only the plan's first 8 steps, `expr:-min(z)` the lowest
point; scale 0 with a goal means no gradient, only the lowest-energy of the sampled plans chosen.
The lookahead follows the planner's stride (the waypoint stays 4 env steps ahead), so a planner
trained with `train --scene hopper --stride 4` runs here unchanged.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dog_core.data.loader import load_offline_dataset
from dog_core.evaluation.evaluate import evaluate_scenario
from dog_core.models.executor import load_executor
from dog_core.planning.agent import AgentConfig
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import Scenario
from dog_core.worlds.registry import get_scene, get_world

VARIANTS: list[tuple[str, str, float, int]] = [
    # (label, goal, scale, replan every)
    ("unguided", "", 0.0, 4),
    ("maximize:z alone (the scenario until it asked for speed too)", "maximize:z", 0.1, 4),
    ("only the first 8 plan steps", "expr:-mean(z[:8])", 0.1, 4),
    ("only the first 16 plan steps", "expr:-mean(z[:16])", 0.1, 4),
    ("scale 0.02", "maximize:z", 0.02, 4),
    ("no gradient: the highest of the plans chosen", "maximize:z", 0.0, 4),
    ("keep the lowest point up", "expr:-min(z)", 0.1, 4),
    ("replan every 12", "maximize:z", 0.1, 12),
    ("replan every 16", "maximize:z", 0.1, 16),
    ("unguided, replan every 16", "", 0.0, 16),
    ("minimize:z, the scenario", "minimize:z", 0.1, 4),
    ("higher with speed, the scenario", "maximize:z ; maximize:vx", 0.1, 4),
    (
        "faster's goal, replanning every 4 steps with the plan's vx, for its height",
        "maximize:vx ; above:z=1.225,w=100",
        0.1,
        4,
    ),
]


def data_windows(dataset_id: str, window: int = 32, after: int = 200) -> None:
    """In the data, what follows a one-hop window with a high mean z: among windows at about the same
    speed, the top and bottom fifth by mean z, and the mean vx and z over the next `after` steps."""
    z, vx, fut_vx, fut_z = [], [], [], []
    for obs in load_offline_dataset(dataset_id).observations:
        for i in range(100, len(obs) - window - after, 16):  # past the standing start
            z.append(obs[i : i + window, 0].mean())
            vx.append(obs[i : i + window, 5].mean())
            fut_vx.append(obs[i + window : i + window + after, 5].mean())
            fut_z.append(obs[i + window : i + window + after, 0].mean())
    z, vx, fut_vx, fut_z = map(np.array, (z, vx, fut_vx, fut_z))
    print(f"{dataset_id}: {len(z)} windows of {window} steps; the next {after} steps after the top / bottom fifth by z")
    print("| window vx (m/s) | top fifth: next vx, z | bottom fifth: next vx, z |\n|---|---|---|")
    for lo in (1.0, 1.4, 1.8):
        band = (vx > lo) & (vx < lo + 0.4)
        q20, q80 = np.quantile(z[band], [0.2, 0.8])
        hi, low = band & (z > q80), band & (z < q20)
        print(
            f"| {lo:.1f}-{lo + 0.4:.1f} | {fut_vx[hi].mean():.2f}, {fut_z[hi].mean():.3f} | "
            f"{fut_vx[low].mean():.2f}, {fut_z[low].mean():.3f} |"
        )


BIAS_PROBES: list[tuple[float, float, str, float]] = [
    # (vx bias, second bias, its dim, its value): the expert told it runs faster / sits otherwise
    (0.0, 0.0, "pitch", 0.0),
    (0.0, 0.0, "pitch", 0.04),
    (0.0, 0.0, "pitch", 0.08),
    (0.5, 0.0, "pitch", 0.0),
    (0.5, 0.0, "pitch", 0.08),
    (0.0, 0.0, "z", -0.05),
    (0.0, 0.0, "z", 0.05),
    (0.0, 0.0, "thigh", -0.1),
]


def expert_bias_probe(episodes: int = 3, steps: int = 1000) -> None:
    """Can biased readings make the expert hop higher at the same speed (data the height goals
    could use)? The linear expert seeing vx + a and one other dim + b: its speed, height, falls."""
    import gymnasium as gym

    from dog_core.worlds.locomotion.ars import LinearPolicy
    from dog_core.worlds.locomotion.datasets import DEFAULT_POLICY_DIR
    from dog_core.worlds.locomotion.env import VX as VX_INDEX
    from dog_core.worlds.locomotion.env import hopper_step

    policy, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "expert")
    w, b = policy.affine()
    env = gym.make("Hopper-v5")
    u = env.unwrapped
    dims = get_scene("hopper").state_dims
    print("| vx reading bias | other reading bias | vx (m/s) | z (m) | falls |\n|---|---|---|---|---|")
    for dv, _, dim, db in BIAS_PROBES:
        bias = w[:, VX_INDEX] * dv + w[:, dims.index(dim)] * db
        vx, z, falls = [], [], 0
        for e in range(episodes):
            obs = env.reset(seed=e)[0].astype(np.float64)
            trace = []
            for _t in range(steps):
                healthy = hopper_step(u.model, u.data, np.clip(w @ obs + b + bias, -1, 1), u.frame_skip, u.dt, obs)[1]
                trace.append((obs[VX_INDEX], obs[0]))
                if not healthy:
                    falls += 1
                    break
            arr = np.array(trace[100:] or trace)  # past the standing start
            vx.append(arr[:, 0].mean())
            z.append(arr[:, 1].mean())
        print(
            f"| {dv:+.2f} | {dim} {db:+.2f} | {np.mean(vx):.2f} | {np.mean(z):.3f} | {falls} of {episodes} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="hopper checkpoint dir (default: the shipped one)")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--json", default=None)
    ap.add_argument("--dataset-id", default="dog/hopper-speeds-v0", help="the data whose windows are summarised")
    ap.add_argument("--no-data", action="store_true", help="skip the dataset's window statistics")
    ap.add_argument("--tiny", action="store_true", help="the test suite's run: 3 variants, 1 episode of 40 steps")
    args = ap.parse_args()
    variants = VARIANTS
    if args.tiny:
        args.episodes, args.max_steps, args.no_data = 1, 40, True
        tiny = ("unguided", "maximize:z alone (the scenario until it asked for speed too)", "minimize:z, the scenario")
        variants = [v for v in VARIANTS if v[0] in tiny]

    world = get_world("hopper")
    directory = args.checkpoint or world.scene.checkpoint_dir
    planner, executor = DiffusionPlanner.load(directory), load_executor(directory)
    lookahead = max(0, 4 // planner.stride - 1)  # the waypoint 4 env steps ahead, T_a = 4
    rows = []
    if not args.no_data:
        data_windows(args.dataset_id)
    expert_bias_probe(*((1, 60) if args.tiny else ()))
    print("| variant | goal | scale | replan every | vx (m/s) | z (m) | falls | s |")
    print("|---|---|---|---|---|---|---|---|")
    for label, goal, scale, every in variants:
        settings = SamplerSettings(samples=args.samples, method="ddim", steps=10, scale=scale)
        cfg = AgentConfig(
            warm_start=False, replan_every=every, max_steps=args.max_steps, path_velocity=0.0, lookahead=lookahead
        )
        t0 = time.perf_counter()
        sc = Scenario(label, goal, scale=scale, description=label)
        m = evaluate_scenario(world, planner, executor, sc, args.episodes, settings, cfg).metrics
        rows.append({"label": label, "goal": goal, "scale": scale, "replan_every": every, **m})
        print(
            f"| {label} | `{goal or '-'}` | {scale:g} | {every} | {m['speed_mean']:.2f} | "
            f"{m['height_mean']:.3f} +- {m['height_std']:.3f} | {round(m['fall_rate'] * args.episodes)} of "
            f"{args.episodes} | {time.perf_counter() - t0:.0f} |",
            flush=True,
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"checkpoint": str(directory), "stride": planner.stride, "rows": rows}))


if __name__ == "__main__":
    main()
