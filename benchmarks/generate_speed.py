"""Env steps per second of the maze data generator (policy + MuJoCo), one process.

    python benchmarks/generate_speed.py [--steps 200000] [--repeats 3]

Prints a markdown table (median over repeats) for every layout. The issue's target is
>= 20,000 steps/s, so that the paper's 1M-step dataset takes under a minute.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import mujoco

from dog_core.worlds.maze import LAYOUT_TEXTS, get_layout
from dog_core.worlds.maze.datasets import GenerateConfig, generate_stream


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, mujoco {mujoco.__version__}"
    )
    print("| layout | steps/s (median) | min | max | 1M steps take |")
    print("|---|---|---|---|---|")
    for name in LAYOUT_TEXTS:
        layout = get_layout(name)
        rates = []
        for r in range(args.repeats):
            t0 = time.perf_counter()
            generate_stream(layout, GenerateConfig(steps=args.steps, seed=r), progress=False)
            rates.append(args.steps / (time.perf_counter() - t0))
        med = statistics.median(rates)
        print(f"| {name} | {med:,.0f} | {min(rates):,.0f} | {max(rates):,.0f} | {1e6 / med:.1f} s |")


if __name__ == "__main__":
    main()
