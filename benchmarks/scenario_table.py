"""Markdown table of an `evaluate --json` report: one row per scenario and method.

python -m dog_core evaluate --scenario all --episodes 100 --method all --json maze.json --plot maze.png
python benchmarks/scenario_table.py maze.json
"""

from __future__ import annotations

import argparse
import json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report")
    args = parser.parse_args()
    report = json.load(open(args.report))
    print(
        "| scenario | method | scale | replans | success | final dist | path length | endpoint mean ± std | contact "
        "| plan p50 / p95 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, methods in report["scenarios"].items():
        for method, m in methods.items():
            rate = f"{100 * m['success_rate']:.0f}%" if "success_rate" in m else "-"
            dist = f"{m['final_distance_mean']:.2f}" if "final_distance_mean" in m else "-"
            mean, std = m["endpoint_mean"], m["endpoint_std"]
            warm = ("warm" if m.get("warm_start") else "cold") + (
                f", ahead {m['lookahead']}" if m.get("lookahead") else ""
            )
            print(
                f"| {name} | {method} | {m['guidance_scale']:g} | {warm} | {rate} | {dist} | {m['path_length_mean']:.2f} | "
                f"({mean[0]:.2f}, {mean[1]:.2f}) ± ({std[0]:.2f}, {std[1]:.2f}) | "
                f"{100 * m['obstacle_contact_rate']:.0f}% | {m['plan_latency_ms_p50']:.0f} / {m['plan_latency_ms_p95']:.0f} ms |"
            )


if __name__ == "__main__":
    main()
