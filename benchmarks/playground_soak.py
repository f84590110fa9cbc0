"""Does the playground stay up under many busy tabs? Eight browser-protocol clients doing random
things to one server for a set time.

    python benchmarks/playground_soak.py [--clients 8] [--minutes 10] [--seed 0] [--scene maze2d-open]
        [--json OUT] [--tiny]

Starts `python launch.py` as its own process on 127.0.0.1 (a free port, rollouts into a temporary
folder) and connects `--clients` browserless clients (tests/viser_client.py, viser's websocket
protocol, loopback only). Each, on its own thread with its own seeded generator, repeats until the
time is up: a random action, then a pause of 0.1-1.0 s. The actions: a click on the floor (now and
then off it), a drag of the target's handle (five moves, 50 ms apart), a slider move (guidance
scale, samples, diffusion steps, replan interval), a goal spec typed into the Spec box (valid ones,
and broken ones the page must refuse), Run / Pause / Step / Reset, an obstacle drawn, a scene
switch and back. An action that the tab cannot do now (a control another scene lacks) is skipped.

Every loop is bounded in count and time: each client stops at the deadline or after
`MAX_ACTIONS`, each wait has a timeout, and the server gets 60 s to start and `STOP_S` to stop.
Reported: actions sent, plan fans received by the clients, the server's own count of replans run
and superseded (latest wins) and errors shown (its `served:` line at shutdown), the notifications
the clients saw by title, the server's resident memory (after warm-up, at the end, peak), whether
it stayed up (alive at the end, answering a new client), whether it stopped on SIGINT within
`STOP_S`, and the clients that lost their connection.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
from viser import _messages as vm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from viser_client import ViserTestClient, decode_frame, free_port, start_playground  # noqa: E402

MAX_ACTIONS = 100_000
"""A client's hard cap on actions, whatever the time."""
STOP_S = 60.0
"""How long the server gets to stop after SIGINT (it flushes every tab's files) before it is killed."""
WARM_UP_S = 60.0
"""Memory is compared against the server's resident size this long after the clients start."""
SPECS = (
    "reach:x=1,y=1",
    "reach:x=4.5,y=2,at=any ; stay-close:w=0.5",
    "partial:x=2",
    "direction:angle=-45",
    "reach:x=2,y=4 ; avoid:circle,cx=3,cy=3,r=0.5,margin=0.25,w=20",
    "reach:x=nan,y=1",  # refused: not a number
    "reach:x=1",  # refused: a parameter missing
    "maximize:q",  # refused: no such dim
    "reach:x=1,y=1 ; ; ;",  # refused: empty terms
    "",  # no goal: the unguided distribution
)
SLIDERS = {
    "Guidance scale": lambda r: round(float(r.uniform(0.0, 1.0)), 2),
    "Samples": lambda r: int(r.choice([8, 16, 32, 64])),
    "Diffusion steps": lambda r: int(r.integers(2, 12)),
    "Replan every (steps)": lambda r: int(r.integers(4, 30)),
}
BUTTONS = ("Run", "Pause", "Step", "Reset")


class SoakClient(ViserTestClient):
    """A test client that keeps only what the soak needs: the newest message per GUI element and
    command (to find controls), counts of plan fans and notifications. The test client keeps every
    message, which over ten minutes would be the soak's own memory growing."""

    def __init__(self, port: int) -> None:
        self.gui: dict[str, dict] = {}
        self.fans = 0
        self.titles: Counter = Counter()
        super().__init__(port)

    def _read(self) -> None:
        try:
            while True:
                for m in decode_frame(self._ws.recv()):
                    kind, name = m["type"], m.get("name", "")
                    if kind == "GuiRemoveMessage":
                        with self._lock:
                            self.gui.pop(m["uuid"], None)
                    elif (kind.startswith("Gui") and "props" in m and "uuid" in m) or kind == "RegisterCommandMessage":
                        with self._lock:
                            self.gui.pop(m["uuid"], None)
                            self.gui[m["uuid"]] = m
                    elif kind in ("LineSegmentsMessage", "SceneNodeUpdateMessage") and name == "/session/plans":
                        self.fans += 1
                    elif kind == "NotificationShowMessage":
                        self.titles[m["props"]["title"]] += 1
        except Exception as e:  # noqa: BLE001 - the connection closed: remember why
            self.closed_reason = f"{type(e).__name__}: {e}"

    def snapshot(self) -> list[dict]:
        with self._lock:
            return list(self.gui.values())


def resident_mb(pid: int) -> float:
    """The process's resident set size now (MB), from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def act(client: SoakClient, rng: np.random.Generator, scene: str) -> str:
    """One random action; returns its kind."""
    kind = str(rng.choice(["click", "drag", "slider", "spec", "button", "obstacle", "switch"],
                          p=[0.25, 0.12, 0.2, 0.15, 0.2, 0.06, 0.02]))  # fmt: skip
    if kind == "click":
        x, y = rng.uniform(-1.0, 7.0, 2) if rng.random() < 0.15 else rng.uniform(0.6, 5.4, 2)
        client.click_floor(float(x), float(y))
    elif kind == "drag":
        for x, y in rng.uniform(0.8, 5.2, (5, 2)):
            client.send(
                vm.TransformControlsUpdateMessage(
                    name="/session/handles/target", wxyz=(1.0, 0.0, 0.0, 0.0), position=(float(x), float(y), 0.05)
                )
            )
            time.sleep(0.05)
    elif kind == "slider":
        label = str(rng.choice(list(SLIDERS)))
        client.set_gui(label, SLIDERS[label](rng))
    elif kind == "spec":
        client.set_gui("Spec", str(rng.choice(SPECS)))
    elif kind == "button":
        client.press(str(rng.choice(BUTTONS)))
    elif kind == "obstacle":
        client.set_gui("Click sets", "circle")
        client.click_floor(*(float(v) for v in rng.uniform(0.8, 5.2, 2)))
        client.set_gui("Click sets", "target")
    else:
        client.set_gui("Scene", "hopper")
        time.sleep(2.0)
        client.set_gui("Scene", scene)
    return kind


def client_loop(port: int, seed: int, deadline: float, scene: str, out: dict) -> None:
    rng = np.random.default_rng(seed)
    sent, skipped = Counter(), 0
    client = SoakClient(port)
    try:
        client.wait(lambda: any(m.get("props", {}).get("label") == "Run" for m in client.snapshot()), 60)
        for _ in range(MAX_ACTIONS):
            if time.time() > deadline or client.closed_reason is not None:
                break
            try:
                sent[act(client, rng, scene)] += 1
            except KeyError:  # a control this tab lacks now (e.g. mid-switch, or the hopper's)
                skipped += 1
            time.sleep(float(rng.uniform(0.1, 1.0)))
    except Exception as e:  # noqa: BLE001 - a client that cannot send any more: the connection went
        client.closed_reason = client.closed_reason or f"{type(e).__name__}: {e}"
    finally:
        out.update(sent=dict(sent), skipped=skipped, fans=client.fans, titles=dict(client.titles),
                   lost=client.closed_reason)  # fmt: skip
        try:
            client.close()
        except Exception:  # noqa: BLE001, S110 - already closed
            pass


def soak(clients: int, seconds: float, seed: int, scene: str) -> dict:
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        server, log, reader = start_playground(port, scene, tmp, [], root=ROOT)
        t0 = time.time()
        results = [{} for _ in range(clients)]
        threads = [
            threading.Thread(target=client_loop, args=(port, seed * 100 + k, t0 + seconds, scene, results[k]))
            for k in range(clients)
        ]
        for t in threads:
            t.start()
        memory: list[tuple[float, float]] = []
        while any(t.is_alive() for t in threads) and server.poll() is None:
            memory.append((time.time() - t0, resident_mb(server.pid)))
            time.sleep(1.0)
        for t in threads:
            t.join(timeout=30)
        alive = server.poll() is None
        answers = killed = False
        if alive:  # a new tab still gets a page
            probe = SoakClient(port)
            answers = probe.wait(lambda: any(m.get("props", {}).get("label") == "Run" for m in probe.snapshot()), 60)
            probe.close()
            server.send_signal(signal.SIGINT)
            try:
                server.wait(timeout=STOP_S)
            except subprocess.TimeoutExpired:
                killed = True
                server.kill()
        reader.join(timeout=5)
    served = next((line for line in log if line.startswith("served:")), "")
    counts = {k.strip(): int(v) for k, v in re.findall(r"([a-z ]+) (\d+)", served.removeprefix("served:"))}
    rss = np.array([m for _, m in memory])
    after = [m for t, m in memory if t >= min(WARM_UP_S, seconds / 4)]
    warm = after[0] if after else float("nan")
    return {
        "clients": clients,
        "seconds": seconds,
        "scene": scene,
        "actions": dict(sum((Counter(r.get("sent", {})) for r in results), Counter())),
        "skipped": sum(r.get("skipped", 0) for r in results),
        "fans_received": sum(r.get("fans", 0) for r in results),
        "notifications": dict(sum((Counter(r.get("titles", {})) for r in results), Counter())),
        "lost_connections": [r.get("lost") for r in results if r.get("lost")],
        "server": counts,
        "server_alive_at_end": alive,
        "server_stopped_on_sigint": alive and not killed,
        "server_answered_new_client": answers,
        "rss_mb": {
            "start": float(rss[0]) if len(rss) else float("nan"),
            "after_warm_up": warm,
            "end": float(rss[-1]) if len(rss) else float("nan"),
            "peak": float(rss.max()) if len(rss) else float("nan"),
        },
        "rss_trace": memory[:: max(1, len(memory) // 60)],
        "server_log_tail": log[-5:],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scene", default="maze2d-open")
    parser.add_argument("--json", default=None)
    parser.add_argument("--tiny", action="store_true", help="2 clients for 8 s (the test suite's)")
    args = parser.parse_args()
    clients, seconds = (2, 8.0) if args.tiny else (args.clients, 60 * args.minutes)
    r = soak(clients, seconds, args.seed, args.scene)
    mem = r["rss_mb"]
    growth = mem["end"] / mem["after_warm_up"] - 1
    print(f"{r['clients']} clients for {r['seconds']:.0f} s on {r['scene']}")
    print(f"actions sent: {sum(r['actions'].values())} {r['actions']} (skipped {r['skipped']})")
    print(f"plan fans received by the clients: {r['fans_received']}")
    print(f"server (its `served:` line at shutdown): {r['server']}")
    print(f"notifications seen: {r['notifications']}")
    print(
        f"server memory (MB): start {mem['start']:.0f}, after warm-up {mem['after_warm_up']:.0f}, "
        f"end {mem['end']:.0f} ({growth:+.0%}), peak {mem['peak']:.0f}"
    )
    print(
        f"server stayed up: {r['server_alive_at_end'] and r['server_answered_new_client']} "
        f"(alive {r['server_alive_at_end']}, answered a new client {r['server_answered_new_client']}); "
        f"lost connections: {len(r['lost_connections'])}; stopped on SIGINT: {r['server_stopped_on_sigint']}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    if not (r["server_alive_at_end"] and r["server_answered_new_client"]):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
