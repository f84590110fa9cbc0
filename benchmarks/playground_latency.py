"""Click-to-lines latency of the playground in a real browser, and the server's peak memory.

    python benchmarks/playground_latency.py [--clicks 30] [--port 8091] [--json OUT] [--screenshot PNG]

Starts `python launch.py` as its own process, drives Debian's chromium through playwright, clicks
the floor `--clicks` times (each an accepted new target, seconds apart) and times each click from
the mouse event to the first websocket frame that carries the redrawn plan lines
(`/session/plans`) into the page. Then reads the server process's peak resident memory (VmHWM).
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
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    root = Path(__file__).resolve().parents[1]
    tmp = Path("/tmp") / f"dog_latency_{args.port}"
    server = subprocess.Popen(
        [sys.executable, "launch.py", "--port", str(args.port), "--rollouts-dir", str(tmp / "rollouts")],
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
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
            page = browser.new_page(viewport={"width": 1200, "height": 800})

            def on_ws(ws):
                ws.on("framereceived", lambda payload: _seen(payload, frames))

            page.on("websocket", on_ws)
            page.goto(f"http://127.0.0.1:{args.port}")
            end = time.time() + 120
            while not frames and time.time() < end:  # the first fan
                page.wait_for_timeout(100)
            page.wait_for_timeout(3000)
            box = page.locator("canvas").first.bounding_box()
            rng = np.random.default_rng(0)
            latencies = []
            for _ in range(args.clicks):
                u, v = rng.uniform(0.38, 0.62), rng.uniform(0.35, 0.65)
                n_before = len(frames)
                t0 = time.perf_counter()
                page.mouse.click(box["x"] + box["width"] * u, box["y"] + box["height"] * v)
                while len(frames) == n_before and time.perf_counter() - t0 < 10:
                    page.wait_for_timeout(2)
                if len(frames) > n_before:
                    latencies.append(1000 * (frames[n_before] - t0))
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
    lat = np.array(latencies)
    report = {
        "clicks": args.clicks,
        "answered": len(lat),
        "p50_ms": float(np.percentile(lat, 50)),
        "p95_ms": float(np.percentile(lat, 95)),
        "server_peak_rss_mb": rss,
    }
    print(
        f"click -> plan lines in the browser: p50 {report['p50_ms']:.0f} ms, p95 {report['p95_ms']:.0f} ms "
        f"({len(lat)}/{args.clicks} clicks answered); launch.py peak RSS {rss:.0f} MB"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))


def _seen(payload, frames: list[float]) -> None:
    """Note the arrival time of frames that carry the plan lines. viser frames are a 16-byte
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


if __name__ == "__main__":
    main()
