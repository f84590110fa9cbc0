"""Does a robot in the page run in real time and stay up? Each preset Run for a set wall time
with the page open.

    python benchmarks/playground_realtime.py [--scene hopper] [--seconds 60] [--presets faster,slower]
        [--checkpoint DIR] [--no-page] [--json OUT] [--tiny]

Starts the playground in this process (the scene's playground model, or `--checkpoint`) and opens
its page in Debian's headless chromium (playwright; software WebGL, so the page's rendering shares
this machine's cores with the planner, as a user's browser on the same machine would). Then, for
each preset: Reset, choose the preset, wait for the first plan, Run, and after `--seconds` of
wall time (or a fall) Pause. Reported per preset: env steps, simulated seconds, the real-time
factor (env steps per wall second over the world's control rate: simulated over wall seconds),
the share of the wall time the rollout waited for due plans (the page runs in lockstep with its
planner, as `evaluate` does), the replans' median latency, how the run ended, and where the CPU
went: the cores the server used, its CPU milliseconds per env step, and the cores the page used.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))

from viser_client import free_port  # noqa: E402

from playground.app import Playground, PlaygroundConfig  # noqa: E402


def run_preset(session, preset: str, seconds: float, max_steps: int | None = None) -> dict:
    """Reset, set the preset, Run for `seconds` of wall time (or until the rollout ends, or
    `max_steps` env steps), Pause."""
    session.reset()
    session.view.preset.value = preset
    session.view._apply_preset()
    session.worker.wait_idle(120)
    latencies: list[float] = []
    planned = session.recording.replan

    def timed_replan(step, plan, *args, **kwargs):  # every followed plan's latency, as the page logs it
        latencies.append(plan.seconds * 1000)
        return planned(step, plan, *args, **kwargs)

    session.recording.replan = timed_replan
    cpu0 = cpu_seconds()
    try:
        t0 = time.perf_counter()
        session.run()
        while session.running and time.perf_counter() - t0 < seconds:
            if max_steps is not None and session.env_step >= max_steps:
                break
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        cpu1 = cpu_seconds()
        if session.running:  # a rollout that ended itself (a fall) keeps its own reason
            session.stop_rollout("paused")
    finally:
        session.recording.replan = planned
    steps, sim = session.env_step, session.sim_time
    server_cpu, page_cpu = cpu1[0] - cpu0[0], cpu1[1] - cpu0[1]
    return {
        "preset": preset,
        "wall_s": wall,
        "env_steps": steps,
        "sim_s": sim,
        "real_time_factor": sim / wall,
        "waiting_share": session._waited_s / wall,
        "replans": len(latencies),
        "replan_ms_p50": float(np.median(latencies)) if latencies else float("nan"),
        "ended": session._stop_reason,
        "fell": session._stop_reason == "fell",
        "server_cores": server_cpu / wall,
        "server_cpu_ms_per_step": 1000 * server_cpu / max(steps, 1),
        "page_cores": page_cpu / wall,
    }


def cpu_seconds() -> tuple[float, float]:
    """CPU seconds used so far by this process (the server) and by its children (the browser,
    which playwright starts under this process), user and system time together."""
    me = psutil.Process()
    t = me.cpu_times()
    children = 0.0
    for child in me.children(recursive=True):
        with contextlib.suppress(psutil.Error):
            c = child.cpu_times()
            children += c.user + c.system
    return t.user + t.system, children


def measure(
    scene: str, presets: list[str], seconds: float, checkpoint: str | None, page: bool, max_steps: int | None = None
) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        config = PlaygroundConfig(
            port=free_port(), scene=scene, checkpoint=checkpoint, rollouts_dir=str(Path(tmp) / "rollouts")
        )
        app = Playground(config)
        browser = pw = client = None
        try:
            if page:
                from playground_latency import FLAGS
                from playwright.sync_api import sync_playwright

                pw = sync_playwright().start()
                browser = pw.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
                tab = browser.new_page(viewport={"width": 1280, "height": 800})
                tab.goto(app.url.replace("0.0.0.0", "127.0.0.1"))
            else:
                from viser_client import ViserTestClient

                client = ViserTestClient(app.server.get_port())
            end = time.time() + 120
            while not app.sessions and time.time() < end:
                time.sleep(0.1)
            if not app.sessions:
                raise SystemExit("error: the page never connected")
            (session,) = app.sessions.values()
            session.worker.wait_idle(120)
            rows = [run_preset(session, p, seconds, max_steps) for p in presets]
            planner = session.shared.planner.meta
            settings = session.settings().describe()
            replan_every = session.agent.config.replan_every
        finally:
            if browser is not None:
                browser.close()
                pw.stop()
            if client is not None:
                client.close()
            app.stop()
    return {
        "scene": scene,
        "checkpoint": checkpoint or "the scene's playground model",
        "planner_unet": planner.get("unet"),
        "settings": settings,
        "replan_every": replan_every,
        "page_open": page,
        "seconds": seconds,
        "rows": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="hopper")
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds per preset")
    parser.add_argument("--presets", default="unguided,faster,slower,higher,lower")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--no-page", action="store_true", help="a browserless client instead of chromium")
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--tiny", action="store_true", help="30 env steps of one preset (at most 60 s), no page (the test suite's)"
    )
    args = parser.parse_args()
    presets = ["faster"] if args.tiny else args.presets.split(",")
    seconds = 60.0 if args.tiny else args.seconds
    max_steps = 30 if args.tiny else None  # a step count, not a wall time: a busy machine runs fewer steps a second
    result = measure(
        args.scene, presets, seconds, args.checkpoint, page=not (args.no_page or args.tiny), max_steps=max_steps
    )
    print(
        f"{result['scene']}, {result['settings']}, replan every {result['replan_every']}, "
        f"page {'open' if result['page_open'] else 'closed'}, {seconds:g} s per preset"
    )
    print(
        "| preset | env steps | sim s | real-time factor | waiting for plans | replans | replan p50 ms | ended "
        "| server cores | server CPU ms per step | page cores |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in result["rows"]:
        print(
            f"| {r['preset']} | {r['env_steps']} | {r['sim_s']:.1f} | {r['real_time_factor']:.2f} | "
            f"{r['waiting_share']:.0%} | {r['replans']} | {r['replan_ms_p50']:.0f} | {r['ended']} | "
            f"{r['server_cores']:.2f} | {r['server_cpu_ms_per_step']:.1f} | {r['page_cores']:.2f} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
