"""Does the fan on the page bend to a click? The share of plan endpoints within 1 m of a clicked
target, read from what the server sends the page, before and after each click.

    python benchmarks/endpoint_share.py [--targets 20] [--seed 0] [--radius 1.0] [--scene maze2d-open] [--json OUT] [--tiny]

Starts the playground in this process (the scene's shipped playground model: the maze's fast
planner) and connects one browserless client (tests/viser_client.py, viser's websocket
protocol), which turns the page's unguided overlay on. Then, for each of `--targets` random points
of the free floor (seeded), it reads the fan in force (the newest `/session/plans` node on the
wire: each plan's polyline ends at its endpoint), clicks the target, waits until the session's
worker is idle and no message has come for half a second, and reads the new fan and the
unguided one from the same noise (`/session/unguided`). Reported per target and on average:
the share of the endpoints within `--radius` of the target before the click (the fan the
previous target left: the page opens on reach (5, 5)), after it, and in the unguided fan.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from viser_client import ViserTestClient, free_port  # noqa: E402

from playground.app import Playground, PlaygroundConfig  # noqa: E402
from playground.views.maze import plan_fan_segments  # noqa: E402


def endpoints(lines: np.ndarray, per_plan: int) -> np.ndarray:
    """A fan node's points [N * per_plan, 2, 3] -> each plan's endpoint [N, 2]."""
    return lines.reshape(-1, per_plan, 2, 3)[:, -1, 1, :2]


def share_within(ends: np.ndarray, target: tuple[float, float], radius: float) -> float:
    return float((np.hypot(ends[:, 0] - target[0], ends[:, 1] - target[1]) <= radius).mean())


def settled(client: ViserTestClient, quiet: float = 0.5, timeout: float = 60.0) -> None:
    """Wait until no message has arrived for `quiet` seconds."""
    n, since, end = len(client.snapshot()), time.time(), time.time() + timeout
    while time.time() - since < quiet and time.time() < end:
        time.sleep(0.05)
        if len(client.snapshot()) != n:
            n, since = len(client.snapshot()), time.time()


def random_targets(layout, count: int, seed: int) -> list[tuple[float, float]]:
    """`count` points uniform over the layout's free floor (rejection sampling), 3 decimals."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = layout.bounds
    out: list[tuple[float, float]] = []
    while len(out) < count:
        x, y = (round(float(v), 3) for v in rng.uniform((x0, y0), (x1, y1)))
        if layout.is_free_point(x, y):
            out.append((x, y))
    return out


def measure(scene: str, targets: int, seed: int, radius: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        app = Playground(PlaygroundConfig(port=free_port(), scene=scene, rollouts_dir=str(Path(tmp) / "rollouts")))
        client = ViserTestClient(app.server.get_port())
        try:
            if not client.wait(lambda: len(app.sessions) == 1, 60):
                raise SystemExit("error: the server never made a session")
            (session,) = app.sessions.values()
            session.worker.wait_idle(120)
            client.set_gui("Unguided overlay", True)
            client.wait(lambda: len(client.line_segments("/session/unguided")) > 0, 60)
            session.worker.wait_idle(120)
            settled(client)
            per_plan = plan_fan_segments(np.zeros((1, session.shared.planner.horizon, 2))).shape[1]
            rows = []
            for target in random_targets(session.view.layout, targets, seed):
                before = endpoints(client.line_segments("/session/plans")[-1], per_plan)
                heard = len(client.line_segments("/session/plans"))
                client.click_floor(*target)
                client.wait(lambda heard=heard: len(client.line_segments("/session/plans")) > heard, 60)
                session.worker.wait_idle(120)
                settled(client)
                after = endpoints(client.line_segments("/session/plans")[-1], per_plan)
                unguided = endpoints(client.line_segments("/session/unguided")[-1], per_plan)
                rows.append(
                    {
                        "target": target,
                        "plans": len(after),
                        "before": share_within(before, target, radius),
                        "after": share_within(after, target, radius),
                        "unguided": share_within(unguided, target, radius),
                    }
                )
        finally:
            client.close()
            app.stop()
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ("before", "after", "unguided")}
    return {"scene": scene, "radius": radius, "seed": seed, "rows": rows, "mean": mean}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radius", type=float, default=1.0, help="metres from the target")
    parser.add_argument("--scene", default="maze2d-open")
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="3 targets (the test suite's)")
    args = parser.parse_args()
    result = measure(args.scene, 3 if args.tiny else args.targets, args.seed, args.radius)
    print("| target | before the click | after | unguided, same noise |\n|---|---|---|---|")
    for r in result["rows"]:
        x, y = r["target"]
        print(f"| ({x:.2f}, {y:.2f}) | {r['before']:.0%} | {r['after']:.0%} | {r['unguided']:.0%} |")
    m = result["mean"]
    gain = f"{m['after'] / m['before']:.1f}x" if m["before"] > 0 else "inf"
    print(f"| **mean** | **{m['before']:.1%}** | **{m['after']:.1%}** ({gain}) | **{m['unguided']:.1%}** |")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
