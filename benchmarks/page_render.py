"""What one redraw of the maze scene costs the page, by what the scene holds (no planner running).

    python benchmarks/page_render.py [--updates 12] [--json OUT] [--tiny]

Serves the playground's maze world (floor and walls, `playground/views/meshes.py`) with a fan of
64 random plans of horizon 64 from its own viser server, no torch, and drives Debian's headless
chromium at the latency harness's 1200 x 800. Every 1.2 s it replaces the fan's points, and the
page's own clock (`PAGE_CLOCK` from benchmarks/playground_latency.py) times each update from
the decoded batch reaching the page's main thread to the second animation frame after it (the
first that can have drawn it). Without a GPU chromium renders WebGL in software (SwiftShader),
so this is the page's share of click-to-lines; the variants say what each part of the scene
costs: shadow passes, the environment map's lighting, and the fan drawn through every step
against every `FAN_EVERY`-th (the playground's).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
from playwright.sync_api import TimeoutError as PlaywrightTimeout

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from playground_latency import FLAGS, PAGE_CLOCK  # noqa: E402

from dog_core.worlds.maze import get_layout  # noqa: E402
from dog_core.worlds.maze.env import PointMazeEnv  # noqa: E402
from playground.views.maze import FAN_EVERY, plan_fan_segments  # noqa: E402
from playground.views.meshes import WALL_RGB, floor_mesh, geoms_mesh  # noqa: E402


@dataclass(frozen=True)
class Variant:
    name: str
    shadows: bool
    environment_map: bool
    fan_every: int
    plans: int = 64


VARIANTS = (
    Variant("before: shadows, full fan (64 x 63 segments)", True, True, 1),
    Variant("shadows, thinned fan (64 x 16)", True, True, FAN_EVERY),
    Variant("no shadows, full fan", False, True, 1),
    Variant("the playground: no shadows, thinned fan", False, True, FAN_EVERY),
    Variant("no shadows, no environment map, thinned fan", False, False, FAN_EVERY),
    Variant("no shadows, one plan (the scene alone)", False, True, 1, 1),
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fan(rng: np.random.Generator, v: Variant) -> tuple[np.ndarray, np.ndarray]:
    xy = np.cumsum(rng.normal(0.0, 0.05, (v.plans, 64, 2)), axis=1) + 2.0
    seg = plan_fan_segments(xy, every=v.fan_every)
    cols = rng.integers(0, 255, (v.plans, 1, 1, 3)).repeat(seg.shape[1], 1).repeat(2, 2).astype(np.uint8)
    return seg.reshape(-1, 2, 3), cols.reshape(-1, 2, 3)


PAINTED = "window.__dog.frames.some(f => f.plans && f.painted !== null)"
PAINT_WAIT_MS = 15_000
"""How long an update may take to be painted before it is counted as not drawn."""


def measure(v: Variant, updates: int, browser) -> list[float]:
    """Arrival -> second animation frame (ms) for `updates` fan updates of one variant."""
    layout = get_layout("open")
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        sc = server.scene
        sc.set_up_direction("+z")
        sc.configure_default_lights(cast_shadow=v.shadows)
        if not v.environment_map:
            sc.configure_environment_map(None)
        sc.add_mesh_trimesh("/world/floor", floor_mesh(layout.bounds))
        walls = geoms_mesh(PointMazeEnv(layout).model, "wall_", WALL_RGB)
        if walls is not None:
            sc.add_mesh_trimesh("/world/walls", walls)
        rows, cols = layout.shape
        cam = server.initial_camera
        cam.look_at = ((rows - 1) / 2, (cols - 1) / 2, 0.0)
        cam.position = ((rows - 1) / 2 - 0.45 * rows, (cols - 1) / 2, 1.15 * max(rows, cols))
        cam.up = (0.0, 0.0, 1.0)
        rng = np.random.default_rng(0)
        points, colors = _fan(rng, v)
        fan = sc.add_line_segments("/session/plans", points, colors, thickness=0.015)
        page = browser.new_page(viewport={"width": 1200, "height": 800})
        page.add_init_script(PAGE_CLOCK)
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        page.wait_for_timeout(4000)
        out = []
        for _ in range(updates):
            page.evaluate("window.__dog.frames = []")
            fan.points, fan.colors = _fan(rng, v)
            page.wait_for_timeout(1200)
            # a loaded machine may paint later: wait for it (bounded), rather than drop the update
            with contextlib.suppress(PlaywrightTimeout):
                page.wait_for_function(PAINTED, timeout=PAINT_WAIT_MS)
            drawn = [f for f in page.evaluate("window.__dog.frames") if f["plans"] and f["painted"] is not None]
            if drawn:
                out.append(drawn[0]["painted"] - drawn[0]["at"])
        page.close()
        return out
    finally:
        server.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=12)
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="two variants, 3 updates each (the test suite's)")
    args = parser.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        sys.exit("error: needs Debian's chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    variants = (VARIANTS[0], VARIANTS[3]) if args.tiny else VARIANTS
    updates = 3 if args.tiny else args.updates
    rows = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=FLAGS)
        for v in variants:
            ms = measure(v, updates, browser)
            rows.append(
                {
                    "variant": v.name,
                    "segments": v.plans * plan_fan_segments(np.zeros((1, 64, 2)), every=v.fan_every).shape[1],
                    "updates": len(ms),
                    "p50_ms": float(np.percentile(ms, 50)) if ms else None,
                    "p95_ms": float(np.percentile(ms, 95)) if ms else None,
                }
            )
        browser.close()
    print("| scene | fan segments | redraw p50 ms | p95 ms |\n|---|---|---|---|")
    for r in rows:
        p50, p95 = (f"{r[k]:.0f}" if r[k] is not None else "-" for k in ("p50_ms", "p95_ms"))
        print(f"| {r['variant']} | {r['segments']} | {p50} | {p95} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows}, indent=2))


if __name__ == "__main__":
    main()
