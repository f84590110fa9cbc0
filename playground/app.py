"""The playground server: loads the scene's model once, serves the static world (its view's), one Session per tab."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import viser

from dog_core.errors import DogError
from dog_core.models.executor import load_executor
from dog_core.planning.planner import TRAIN_HINT, DiffusionPlanner
from dog_core.recording import RerunRecorder
from dog_core.worlds.registry import DEFAULT_SCENE, World, get_world
from playground.session import Session


def load_models(directory, hint: str):
    """The planner and executor, loaded on a short-lived thread so that the main thread never runs a
    torch op. Why: once the main thread has entered one of torch's OpenMP (libgomp) parallel regions,
    torch on every other thread runs ~2.5x slower here, and the sessions plan on worker threads
    (measured: one 64-plan DDIM-10 plan 450 ms on a worker after a single small matmul on the main
    thread, against 150-200 ms without; docs/benchmarks.md)."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="load-models") as pool:
        return pool.submit(
            lambda: (DiffusionPlanner.load(directory, hint=hint), load_executor(directory, hint=hint))
        ).result()


@dataclass(frozen=True)
class PlaygroundConfig:
    """Start the DOG playground (a viser server): where to serve and what to load."""

    host: str = "127.0.0.1"
    """Interface to bind (0.0.0.0 for all)."""
    port: int = 8080
    scene: str = DEFAULT_SCENE
    checkpoint: str | None = None
    """Checkpoint dir (default: the scene's shipped one for the playground; maze2d-open: its fast planner)."""
    record: str | None = None
    """Record the whole server session (every tab) to this .rrd from the start."""
    rollouts_dir: str = "rollouts"
    """Every rollout run in the UI is written here, recorded or not."""
    recordings_dir: str = "recordings"
    """Where the UI's Record toggle writes its timestamped files."""
    threads: int | None = None
    """torch's intra-op threads for planning; None: one per core but one, left to the browser (`default_threads`)."""
    shadows: bool = False
    """Let the default lights cast shadows. Off by default: a page rendered without a GPU (chromium
    falls back to software WebGL) spends ~60 ms more per frame on the shadow passes (docs/benchmarks.md)."""

    def check(self) -> None:
        """A one-line DogError for a value no server can use (not `__post_init__`: tyro would catch
        the error there and print its own box instead of the one line)."""
        if self.threads is not None and self.threads < 1:
            raise DogError(f"--threads must be >= 1, got {self.threads}")
        if not 0 <= self.port <= 65535:
            raise DogError(f"--port must be in 0..65535, got {self.port}")


def default_threads() -> int:
    """One torch thread per core but one, which is left to the browser and the websocket. Why: torch's
    OpenMP threads spin between the many small ops of a plan, and on 2 cores a page on the same machine
    then starves (measured with benchmarks/playground_latency.py: click to first lines 348 ms p50 and
    the final plan 2267 ms with 2 threads, 158 / 469 ms with 1)."""
    return max(1, (os.cpu_count() or 2) - 1)


@dataclass
class Shared:
    """What every session uses: the world, the planner and executor (loaded once), and recording."""

    world: World
    planner: object
    executor: object
    plan_lock: threading.Lock
    make_recorder: Callable[[Path, str], RerunRecorder]
    """Opens a recorder of this world at a path, with a recording name."""
    rollouts_dir: Path
    recordings_dir: Path
    recorder: RerunRecorder | None = None
    """The server-wide `--record` file, if any."""


class Playground:
    """A running viser server with the shared model and a session per connected client."""

    def __init__(self, config: PlaygroundConfig) -> None:
        from playground.views import view_for

        config.check()
        world = get_world(config.scene)
        scene, view = world.scene, view_for(world)
        import torch

        torch.set_num_threads(config.threads or default_threads())
        directory = config.checkpoint or scene.playground_checkpoint_dir
        hint = TRAIN_HINT.format(scene=scene.name, dataset=scene.default_dataset_id, out=directory)
        self.sessions: dict[int, Session] = {}
        self._stopped = False
        planner, executor = load_models(directory, hint)

        def make_recorder(path: Path, name: str) -> RerunRecorder:
            return world.recorder(path, planner.checkpoint_id, name)

        recorder = None
        if config.record:
            try:
                recorder = make_recorder(Path(config.record), f"playground session {time.strftime('%Y-%m-%d %H:%M')}")
                print(f"recording the session to {config.record}")
            except DogError as e:
                print(f"warning: {e}; the playground runs without recording", file=sys.stderr)
        self.shared = Shared(
            world=world,
            planner=planner,
            executor=executor,
            plan_lock=threading.Lock(),
            make_recorder=make_recorder,
            rollouts_dir=Path(config.rollouts_dir),
            recordings_dir=Path(config.recordings_dir),
            recorder=recorder,
        )
        self.server = viser.ViserServer(host=config.host, port=config.port, label=view.label)
        self.server.scene.configure_default_lights(cast_shadow=config.shadows)
        view.draw_world(self.server, world)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _connect(self, client: viser.ClientHandle) -> None:
        self.sessions[client.client_id] = Session(client, self.shared)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        """Close every session (flushing its files), the shared recording, then the server (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        for s in list(self.sessions.values()):
            s.close()
        if self.shared.recorder is not None:
            self.shared.recorder.close()
        self.server.stop()


def _interrupt(signum, frame):  # SIGTERM ends the server like Ctrl-C: files flushed, then exit
    raise KeyboardInterrupt


def run(config: PlaygroundConfig) -> None:
    """Serve until Ctrl-C or SIGTERM."""
    app = Playground(config)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    print(f"DOG playground on {app.url}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
        signal.signal(signal.SIGTERM, previous)
        if app.shared.recorder is not None:
            print(f"session recorded to {app.shared.recorder.path}", flush=True)
