"""The playground server: loads the scene's model once, serves the static world, one Session per tab."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import viser

from dog_core.envs import get_layout
from dog_core.envs.point_maze import PointMazeEnv
from dog_core.errors import DogError
from dog_core.models.executor import load_executor
from dog_core.planning.planner import TRAIN_HINT, DiffusionPlanner
from dog_core.recording import RerunRecorder
from dog_core.scenes import get_scene
from playground.session import Session, Shared
from playground.world_meshes import WALL_RGB, floor_mesh, geoms_mesh


def load_models(directory, hint: str):
    """The planner and executor, loaded on a short-lived thread so that the main thread never runs a
    torch op. Why: once the main thread has entered one of torch's OpenMP (libgomp) parallel regions,
    torch on every other thread runs ~2.5x slower here, and the sessions plan on worker threads
    (measured: one 64-plan DDIM-10 plan 450 ms on a worker after a single small matmul on the main
    thread, against 150-200 ms without; README, "Interactive-rate replanning")."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="load-models") as pool:
        return pool.submit(
            lambda: (DiffusionPlanner.load(directory, hint=hint), load_executor(directory, hint=hint))
        ).result()


@dataclass(frozen=True)
class PlaygroundConfig:
    """Where to serve and what to load."""

    host: str = "127.0.0.1"
    port: int = 8080
    scene: str = "maze2d-open"
    checkpoint: str | None = None
    record: str | None = None
    """Record the whole server session (every tab) to this .rrd from the start."""
    rollouts_dir: str = "rollouts"
    """Every rollout run in the UI is written here, recorded or not."""
    recordings_dir: str = "recordings"
    """Where the UI's Record toggle writes its timestamped files."""
    threads: int | None = None
    """torch's intra-op threads for planning; None: one per core but one (`default_threads`)."""
    shadows: bool = False
    """Let the default lights cast shadows. Off by default: a page rendered without a GPU (chromium
    falls back to software WebGL) spends ~60 ms more per frame on the shadow passes (README)."""


def default_threads() -> int:
    """One torch thread per core but one, which is left to the browser and the websocket. Why: torch's
    OpenMP threads spin between the many small ops of a plan, and on 2 cores a page on the same machine
    then starves (measured with benchmarks/playground_latency.py: click to first lines 348 ms p50 and
    the final plan 2267 ms with 2 threads, 158 / 469 ms with 1)."""
    return max(1, (os.cpu_count() or 2) - 1)


class Playground:
    """A running viser server with the shared model and a session per connected client."""

    def __init__(self, config: PlaygroundConfig) -> None:
        scene = get_scene(config.scene)
        import torch

        torch.set_num_threads(config.threads or default_threads())
        directory = config.checkpoint or scene.playground_checkpoint_dir
        hint = TRAIN_HINT.format(scene=scene.name, dataset=scene.default_dataset_id, out=directory)
        self.sessions: dict[int, object] = {}
        self._stopped = False
        if scene.layout is None:
            self._init_hopper(config, scene, directory, hint)
            return
        layout = get_layout(scene.layout)
        planner, executor = load_models(directory, hint)
        model = PointMazeEnv(layout).model

        def make_recorder(path: Path, name: str) -> RerunRecorder:
            return RerunRecorder(
                path,
                scene=scene.name,
                checkpoint=planner.checkpoint_id,
                model=model,
                bounds=layout.bounds,
                recording_name=name,
            )

        recorder = None
        if config.record:
            try:
                recorder = make_recorder(Path(config.record), f"playground session {time.strftime('%Y-%m-%d %H:%M')}")
                print(f"recording the session to {config.record}")
            except DogError as e:
                print(f"warning: {e}; the playground runs without recording", file=sys.stderr)
        self.shared = Shared(
            layout=layout,
            planner=planner,
            executor=executor,
            plan_lock=threading.Lock(),
            make_recorder=make_recorder,
            rollouts_dir=Path(config.rollouts_dir),
            recordings_dir=Path(config.recordings_dir),
            recorder=recorder,
        )
        self.server = viser.ViserServer(host=config.host, port=config.port, label="DOG Playground")
        self.server.scene.configure_default_lights(cast_shadow=config.shadows)
        self._session_type = Session
        self._draw_world(layout)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _init_hopper(self, config: PlaygroundConfig, scene, directory, hint: str) -> None:
        """The hopper scene: the robot and its ghost poses (playground/hopper_session.py)."""
        from dog_core.recording import HopperRecorder
        from playground.hopper_session import HopperSession, HopperShared

        planner, executor = load_models(directory, hint)
        env = scene.make_env()
        model = env.unwrapped.model

        def make_recorder(path: Path, name: str) -> RerunRecorder:
            return HopperRecorder(
                path, scene=scene.name, checkpoint=planner.checkpoint_id, model=model, dt=scene.dt, recording_name=name
            )

        recorder = None
        if config.record:
            try:
                recorder = make_recorder(Path(config.record), f"playground session {time.strftime('%Y-%m-%d %H:%M')}")
                print(f"recording the session to {config.record}")
            except DogError as e:
                print(f"warning: {e}; the playground runs without recording", file=sys.stderr)
        self.shared = HopperShared(
            planner=planner,
            executor=executor,
            plan_lock=threading.Lock(),
            make_recorder=make_recorder,
            rollouts_dir=Path(config.rollouts_dir),
            recordings_dir=Path(config.recordings_dir),
            recorder=recorder,
        )
        self.server = viser.ViserServer(host=config.host, port=config.port, label="DOG Playground: hopper")
        self.server.scene.configure_default_lights(cast_shadow=config.shadows)
        self._session_type = HopperSession
        cam = self.server.initial_camera
        cam.look_at, cam.position, cam.up = (0.0, 0.0, 0.8), (0.5, -4.0, 1.4), (0.0, 0.0, 1.0)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _draw_world(self, layout) -> None:
        model = PointMazeEnv(layout).model
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_mesh_trimesh("/world/floor", floor_mesh(layout.bounds))
        walls = geoms_mesh(model, "wall_", WALL_RGB)
        if walls is not None:
            sc.add_mesh_trimesh("/world/walls", walls)
        rows, cols = layout.shape
        cx, cy = (rows - 1) / 2, (cols - 1) / 2
        cam = self.server.initial_camera
        cam.look_at = (cx, cy, 0.0)
        cam.position = (cx - 0.45 * rows, cy, 1.15 * max(rows, cols))
        cam.up = (0.0, 0.0, 1.0)

    def _connect(self, client: viser.ClientHandle) -> None:
        self.sessions[client.client_id] = self._session_type(client, self.shared)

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
