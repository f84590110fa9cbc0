"""Click-to-lines latency of the playground in a real browser, and the server's peak memory.

    python benchmarks/playground_latency.py [--clicks 30] [--port 8091] [--json OUT] [--screenshot PNG] [--threads N] [--shadows]

Starts `python launch.py` as its own process, drives Debian's chromium through playwright, clicks
the floor `--clicks` times (each an accepted new target, seconds apart) and times each click from
the mouse event to the first websocket frame that carries the redrawn plan lines
(`/session/plans`) into the page (the session's cheap preview, if it draws one), and to the
frame that carries the final plan's status line ("plan: N ms"). Those times are taken in this
process, when playwright delivers the frame events, so they hold its own delivery lag (the
CDP pipe, a busy 2-core machine); the page's own clock (`PAGE_CLOCK`, performance.now() inside
the page) times the same click from its pointerdown to the moment the decoded batch carrying the
lines reaches the page from viser's websocket worker, and to the second animation frame after it
(the first that can draw them). Then reads
the server process's peak resident memory (VmHWM).

`--no-browser` times the server's own part instead, in this process: a floor click handed to
the session (as viser hands it over) to the moment the first plan lines, and the final ones,
are drawn; the difference from the browser's numbers is the page's share (the websocket, and a
software-rendered page sharing the CPU).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


PAGE_CLOCK = """
// The page's own clock (performance.now()), free of playwright's event delivery lag: when the
// pointer went down, and when each batch of decoded messages reached the page's main thread from
// viser's websocket worker (whether it holds the plan lines), and when the second animation frame
// after it began (the first that can draw what the batch changed).
window.__dog = {down: null, frames: []};
addEventListener("pointerdown", () => { window.__dog.down = performance.now(); }, true);
const NativeWorker = window.Worker;
window.Worker = function (...args) {
  const worker = new NativeWorker(...args);
  worker.addEventListener("message", (event) => {
    const d = event.data;
    if (!d || d.type !== "message_batch") return;
    const plans = d.messages.some((m) => m && m.name === "/session/plans");
    const f = {at: performance.now(), plans: plans, painted: null};
    window.__dog.frames.push(f);
    requestAnimationFrame(() => requestAnimationFrame((t) => { f.painted = t; }));
  });
  return worker;
};
window.Worker.prototype = NativeWorker.prototype;
"""


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=30)
    parser.add_argument("--port", type=int, default=8091)
    parser.add_argument("--json", default=None)
    parser.add_argument("--screenshot", default=None, help="save the page after the clicks (the README's image)")
    parser.add_argument("--threads", type=int, default=None, help="launch.py --threads (torch threads for planning)")
    parser.add_argument("--shadows", action="store_true", help="launch.py --shadows (the lights cast shadows)")
    parser.add_argument("--no-browser", action="store_true", help="time the server's part only, in this process")
    args = parser.parse_args()
    if args.no_browser:
        server_side(args)
        return
    from playwright.sync_api import sync_playwright

    root = Path(__file__).resolve().parents[1]
    tmp = Path("/tmp") / f"dog_latency_{args.port}"
    server = subprocess.Popen(
        [sys.executable, "launch.py", "--port", str(args.port), "--rollouts-dir", str(tmp / "rollouts")]
        + ([] if args.threads is None else ["--threads", str(args.threads)])
        + (["--shadows"] if args.shadows else []),
        cwd=root,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        for line in server.stdout:
            if "DOG playground on" in line:
                break
        frames: list[float] = []
        finals: list[float] = []
        sent: list[float] = []
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
            page = browser.new_page(viewport={"width": 1200, "height": 800})

            def on_ws(ws):
                ws.on("framereceived", lambda payload: _seen(payload, frames, finals))
                ws.on("framesent", lambda payload: _sent(payload, sent))

            page.on("websocket", on_ws)
            page.add_init_script(PAGE_CLOCK)
            page.goto(f"http://127.0.0.1:{args.port}")
            end = time.time() + 120
            while not frames and time.time() < end:  # the first fan
                page.wait_for_timeout(100)
            page.wait_for_timeout(3000)
            box = page.locator("canvas").first.bounding_box()
            rng = np.random.default_rng(0)
            latencies, final_latencies, to_server, in_page, painted = [], [], [], [], []
            for _ in range(args.clicks):
                u, v = rng.uniform(0.38, 0.62), rng.uniform(0.35, 0.65)
                n_before, f_before, s_before = len(frames), len(finals), len(sent)
                page.evaluate("window.__dog.frames = []; window.__dog.down = null")
                t0 = time.perf_counter()
                page.mouse.click(box["x"] + box["width"] * u, box["y"] + box["height"] * v)
                while len(finals) == f_before and time.perf_counter() - t0 < 10:
                    page.wait_for_timeout(2)
                if len(frames) > n_before:
                    page.wait_for_timeout(300)  # the page's next frames, after the lines' message
                    clock = page.evaluate("window.__dog")
                    arrived = [f for f in clock["frames"] if f["plans"] and f["painted"] is not None]
                    if clock["down"] is not None and arrived:
                        in_page.append(arrived[0]["at"] - clock["down"])
                        painted.append(arrived[0]["painted"] - clock["down"])
                    latencies.append(1000 * (frames[n_before] - t0))
                    if len(sent) > s_before:
                        to_server.append(1000 * (sent[s_before] - t0))
                if len(finals) > f_before:
                    final_latencies.append(1000 * (finals[f_before] - t0))
                page.wait_for_timeout(1500)  # let the worker go idle between clicks
            if args.screenshot:
                page.mouse.click(box["x"] + box["width"] * 0.6, box["y"] + box["height"] * 0.42)
                page.wait_for_timeout(3000)
                page.screenshot(path=args.screenshot)
            browser.close()
        rss = peak_rss_mb(server.pid)
    finally:
        server.terminate()
        server.wait(timeout=30)
    lat, final, out = np.array(latencies), np.array(final_latencies), np.array(to_server)
    report = {
        "clicks": args.clicks,
        "answered": len(lat),
        "p50_ms": float(np.percentile(lat, 50)),
        "p95_ms": float(np.percentile(lat, 95)),
        "final_answered": len(final),
        "final_p50_ms": float(np.percentile(final, 50)) if len(final) else None,
        "final_p95_ms": float(np.percentile(final, 95)) if len(final) else None,
        "server_peak_rss_mb": rss,
        "page_clock_p50_ms": float(np.percentile(in_page, 50)) if in_page else None,
        "page_clock_p95_ms": float(np.percentile(in_page, 95)) if in_page else None,
        "page_painted_p50_ms": float(np.percentile(painted, 50)) if painted else None,
        "page_painted_p95_ms": float(np.percentile(painted, 95)) if painted else None,
        "click_sent_p50_ms": float(np.percentile(out, 50)) if len(out) else None,
        "click_sent_p95_ms": float(np.percentile(out, 95)) if len(out) else None,
    }
    print(
        f"click -> first plan lines in the browser: p50 {report['p50_ms']:.0f} ms, p95 {report['p95_ms']:.0f} ms "
        f"({len(lat)}/{args.clicks} clicks answered); launch.py peak RSS {rss:.0f} MB"
    )
    if in_page:
        print(
            f"  the page's own clock, pointerdown -> the lines reach the page: p50 {report['page_clock_p50_ms']:.0f} ms, "
            f"p95 {report['page_clock_p95_ms']:.0f} ms; -> the second animation frame after it: "
            f"p50 {report['page_painted_p50_ms']:.0f} ms, p95 {report['page_painted_p95_ms']:.0f} ms"
        )
    if len(out):
        print(
            f"  of which click -> the page sends the pointer event: p50 {report['click_sent_p50_ms']:.0f} ms, "
            f"p95 {report['click_sent_p95_ms']:.0f} ms"
        )
    if len(final):
        print(
            f"click -> final plan (the Sampler panel's settings): p50 {report['final_p50_ms']:.0f} ms, "
            f"p95 {report['final_p95_ms']:.0f} ms ({len(final)}/{args.clicks})"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))


def server_side(args: argparse.Namespace) -> None:
    """Click-to-drawn inside the server: the session's click handler, preview and final plan."""
    import tempfile
    from types import SimpleNamespace

    import torch

    from playground.app import Playground, PlaygroundConfig

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    app = Playground(PlaygroundConfig(port=args.port, rollouts_dir=tempfile.mkdtemp(prefix="dog_latency_")))
    try:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from viser_client import ViserTestClient  # one tab without a browser: the test suite's

        tab = ViserTestClient(args.port)
        end = time.time() + 60
        while not app.sessions and time.time() < end:
            time.sleep(0.05)
        session = next(iter(app.sessions.values()))
        session.worker.wait_idle(120)
        drawn: list[float] = []
        view = session.view  # the maze view draws the plans
        draw = view.draw_plan

        def timed_draw(plan, anchor=None):
            line = draw(plan, anchor)
            drawn.append(time.perf_counter())
            return line

        view.draw_plan = timed_draw
        rng = np.random.default_rng(0)
        first, final = [], []
        while len(first) < args.clicks:
            x, y = rng.uniform(0.6, 5.4), rng.uniform(0.6, 5.4)
            if not view.layout.is_free_point(x, y):
                continue
            drawn.clear()
            t0 = time.perf_counter()
            view.on_scene_click(SimpleNamespace(ray_origin=(x, y, 10.0), ray_direction=(0.0, 0.0, -1.0)))
            session.worker.wait_idle(60)
            first.append(1000 * (drawn[0] - t0))
            final.append(1000 * (drawn[-1] - t0))
        tab.close()
    finally:
        app.stop()
    print(
        f"server only, click -> first plan lines drawn: p50 {np.percentile(first, 50):.0f} ms, "
        f"p95 {np.percentile(first, 95):.0f} ms; -> final plan drawn: p50 {np.percentile(final, 50):.0f} ms, "
        f"p95 {np.percentile(final, 95):.0f} ms ({args.clicks} clicks)"
    )
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "clicks": args.clicks,
                    "server_first_p50_ms": float(np.percentile(first, 50)),
                    "server_first_p95_ms": float(np.percentile(first, 95)),
                    "server_final_p50_ms": float(np.percentile(final, 50)),
                    "server_final_p95_ms": float(np.percentile(final, 95)),
                },
                indent=2,
            )
        )


def _sent(payload, sent: list[float]) -> None:
    """Note when the page sends a floor click (viser's ScenePointerMessage) to the server."""
    data = payload if isinstance(payload, bytes) else payload.encode()
    if b"ScenePointerMessage" in data:
        sent.append(time.perf_counter())


def _seen(payload, frames: list[float], finals: list[float]) -> None:
    """Note the arrival time of frames that carry the plan lines, and of those that carry the
    final plan's status line. viser frames are a 16-byte
    header (two uint64 lengths) and a zstd payload (viser depends on zstandard)."""
    import zstandard

    now = time.perf_counter()
    data = payload if isinstance(payload, bytes) else payload.encode()
    if data[16:20] == b"\x28\xb5\x2f\xfd":
        size = int.from_bytes(data[:8], "little")
        try:
            data = zstandard.ZstdDecompressor().decompress(data[16:], max_output_size=max(size, 1) * 4 + (1 << 20))
        except zstandard.ZstdError:
            return
    if b"/session/plans" in data:
        frames.append(now)
    if b"plan: " in data:
        finals.append(now)


if __name__ == "__main__":
    main()
