"""Many tabs, one planner: replan latency per tab with the batched planner against one request
at a time, and the server's memory.

    python benchmarks/many_tabs.py [--clients 8] [--seconds 60] [--samples N] [--scene maze2d-open] [--json OUT] [--tiny]

For each mode (`launch.py`, the default: replans gathered by `PlanBatcher`; then
`launch.py --no-batch-replans`: each replan its own network call under the server's lock),
starts the server as its own process on 127.0.0.1 and connects `--clients` browser-protocol
clients (tests/viser_client.py, viser's websocket protocol); then, for the unit the others are
measured in, one client alone. Each client clicks a target of its
own and presses Run, then every 2-3 s clicks a new one (and Run again if the episode ended), so
every tab replans in closed loop the whole time, all on one planner. Reported per mode, from the
server's own `served:` line at shutdown: replans run, per-tab replan latency p50 / p95 (the wait
for the shared model included, as the tab sees it), and for the batched mode the network calls
made; and the server's resident memory (peak VmHWM, and at the end).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from viser_client import ViserTestClient, free_port, start_playground  # noqa: E402


def memory_mb(pid: int) -> dict[str, float]:
    """Resident now (VmRSS) and peak (VmHWM) of a process, MB."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key = line.split(":")[0]
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(line.split()[1]) / 1024
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU time a process has used so far (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def client_loop(port: int, seed: int, deadline: float, samples: int | None, out: dict) -> None:
    rng = np.random.default_rng(seed)
    client = ViserTestClient(port)
    clicks = 0
    try:
        client.wait(lambda: any(m.get("props", {}).get("label") == "Run" for m in client.snapshot()), 60)
        if samples is not None:
            client.set_gui("Samples", samples)
        while time.time() < deadline:
            client.click_floor(*(float(v) for v in rng.uniform(0.8, 5.2, 2)))
            time.sleep(0.3)
            client.press("Run")
            clicks += 1
            time.sleep(float(rng.uniform(2.0, 3.0)))
    except Exception as e:  # noqa: BLE001 - the connection went: say so in the report
        out["lost"] = f"{type(e).__name__}: {e}"
    finally:
        out["clicks"] = clicks
        try:
            client.close()
        except Exception:  # noqa: BLE001, S110 - already closed
            pass


def serve(clients: int, seconds: float, scene: str, batched: bool, samples: int | None = None) -> dict:
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        server, log, reader = start_playground(port, scene, tmp, [] if batched else ["--no-batch-replans"], root=ROOT)
        t0, server_cpu0 = time.time(), cpu_seconds(server.pid)
        own = resource.getrusage(resource.RUSAGE_SELF)
        results = [{} for _ in range(clients)]
        threads = [
            threading.Thread(target=client_loop, args=(port, 100 + k, t0 + seconds, samples, results[k]))
            for k in range(clients)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=seconds + 120)
        memory = memory_mb(server.pid)
        server_cpu = cpu_seconds(server.pid) - server_cpu0
        now = resource.getrusage(resource.RUSAGE_SELF)
        clients_cpu = (now.ru_utime + now.ru_stime) - (own.ru_utime + own.ru_stime)
        wall = time.time() - t0
        server.send_signal(
            signal.SIGTERM
        )  # the server stops on it as on Ctrl-C; a SIGINT is ignored when run in the background
        asked, killed = time.time(), False
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            killed = True
            server.kill()
        stop_s = time.time() - asked
        reader.join(timeout=5)
    served = next((line for line in log if line.startswith("served:")), "")
    latency = re.search(r"replan ms p50=(\d+) p95=(\d+)", served)
    counts = dict(
        (k.strip(), int(v)) for k, v in re.findall(r"(replans run|replans batched|network calls) (\d+)", served)
    )
    return {
        "mode": ("batched" if batched else "one at a time") if clients > 1 else "one tab alone",
        "clients": clients,
        "samples": samples,
        "replans": counts.get("replans run"),
        "network_calls": counts.get("network calls") if batched else counts.get("replans run"),
        "batched_requests": counts.get("replans batched"),
        "replan_p50_ms": int(latency.group(1)) if latency else None,
        "replan_p95_ms": int(latency.group(2)) if latency else None,
        "server_cores": server_cpu / wall,
        "clients_cores": clients_cpu / wall,
        "rss_end_mb": memory.get("VmRSS"),
        "rss_peak_mb": memory.get("VmHWM"),
        "clicks": sum(r.get("clicks", 0) for r in results),
        "lost_connections": [r["lost"] for r in results if "lost" in r],
        "served": served.strip(),
        "server_log_tail": log[-8:],
        "stop_s": stop_s,
        "killed": killed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--scene", default="maze2d-open")
    parser.add_argument("--samples", type=int, default=None, help="plans per tab (default: the page's)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="2 clients for 8 s per mode (the test suite's)")
    args = parser.parse_args()
    clients, seconds = (2, 8.0) if args.tiny else (args.clients, args.seconds)
    rows = [serve(clients, seconds, args.scene, batched, args.samples) for batched in (True, False)]
    if not args.tiny:  # what one tab costs on its own, the unit the others are compared with
        rows.append(serve(1, seconds, args.scene, True, args.samples))
    per_tab = f"{args.samples} plans per tab" if args.samples else "the page's plans per tab"
    print(f"{clients} clients for {seconds:.0f} s each on {args.scene}, {per_tab}")
    print("| mode | tabs | replans | network calls | replan p50 / p95 per tab (ms) | cores: server / clients "
          "| server memory end / peak (MB) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['mode']} | {r['clients']} | {r['replans']} | {r['network_calls']} | {r['replan_p50_ms']} / "
            f"{r['replan_p95_ms']} | {r['server_cores']:.2f} / {r['clients_cores']:.2f} "
            f"| {r['rss_end_mb']:.0f} / {r['rss_peak_mb']:.0f} |"
        )
    for r in rows:
        if r["lost_connections"]:
            print(f"{r['mode']}: lost connections: {r['lost_connections']}")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"clients": clients, "seconds": seconds, "scene": args.scene, "rows": rows}, indent=2)
        )


if __name__ == "__main__":
    main()
