"""The playground server: one Session per tab, each on a scene its Scene dropdown picks; each scene's
model is loaded once, on first use, and shared by every tab on that scene."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import viser

from dog_core.devices import resolve_device
from dog_core.errors import DogError
from dog_core.language import EndpointConfig
from dog_core.models.executor import load_executor
from dog_core.planning.batching import PlanBatcher
from dog_core.planning.guided import Plan, sample_plans
from dog_core.planning.planner import TRAIN_HINT, DiffusionPlanner
from dog_core.recording import RerunRecorder
from dog_core.worlds.registry import DEFAULT_SCENE, World, get_world, worlds
from playground.memory_trim import PeriodicTrim, trim
from playground.session import Session


def load_models(directory, hint: str, device=None):
    """The planner and executor, loaded on a short-lived thread so that the main thread never runs a
    torch op. Why: once the main thread has entered one of torch's OpenMP (libgomp) parallel regions,
    torch on every other thread runs ~2.5x slower here, and the sessions plan on worker threads
    (measured: one 64-plan DDIM-10 plan 450 ms on a worker after a single small matmul on the main
    thread, against 150-200 ms without; docs/benchmarks.md)."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="load-models") as pool:
        return pool.submit(
            lambda: (
                DiffusionPlanner.load(directory, hint=hint, device=device),
                load_executor(directory, hint=hint, device=device),
            )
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
    device: str = "auto"
    """Where the networks run: auto (CUDA when there, else the CPU), cpu, cuda, cuda:N or mps."""
    batch_replans: bool = True
    """Gather the replans that every tab asks for at once into one network call
    (`dog_core.planning.batching`); --no-batch-replans serves them one at a time."""
    shadows: bool = False
    """Let the default lights cast shadows. Off by default: a page rendered without a GPU (chromium
    falls back to software WebGL) spends ~60 ms more per frame on the shadow passes (docs/benchmarks.md)."""

    llm_base_url: str | None = None
    """The chat-completions endpoint the page's "Describe the goal" box sends sentences to (default:
    $OPENAI_BASE_URL); the sentence goes nowhere else."""
    llm_model: str | None = None
    """The model name that endpoint serves (default: $OPENAI_MODEL)."""
    llm_api_key_env: str = "OPENAI_API_KEY"
    """The environment variable holding its API key (read by the server, never sent to the page)."""
    llm_timeout: float = 60.0
    """Seconds to wait for each answer."""

    def language(self) -> EndpointConfig:
        return EndpointConfig(self.llm_base_url, self.llm_model, self.llm_api_key_env, self.llm_timeout)

    def check(self) -> None:
        """A one-line DogError for a value no server can use (not `__post_init__`: tyro would catch
        the error there and print its own box instead of the one line)."""
        if self.threads is not None and self.threads < 1:
            raise DogError(f"--threads must be >= 1, got {self.threads}")
        if not 0 <= self.port <= 65535:
            raise DogError(f"--port must be in 0..65535, got {self.port}")


REFRAME_S = 1.0
"""After a scene switch the camera is framed at once and again this many seconds later."""


def default_threads() -> int:
    """One torch thread per core but one, which is left to the browser and the websocket. Why: torch's
    OpenMP threads spin between the many small ops of a plan, and on 2 cores a page on the same machine
    then starves (measured with benchmarks/playground_latency.py: click to first lines 348 ms p50 and
    the final plan 2267 ms with 2 threads, 158 / 469 ms with 1)."""
    return max(1, (os.cpu_count() or 2) - 1)


def shipped_scenes() -> list[str]:
    """Every scene whose playground model is on disk now (planner and executor), in the registry's
    order: read at each tab's connect, so a model that finishes training appears without a restart."""
    out = []
    for name, world in worlds().items():
        directory = world.scene.playground_checkpoint_dir
        if all((directory / f).is_file() for f in ("planner.json", "executor.json")):
            out.append(name)
    return out


@dataclass
class Shared:
    """What every session on one scene uses: the world, the planner and executor (loaded once), and recording."""

    world: World
    planner: object
    executor: object
    plan_lock: threading.Lock
    sampler: Callable[..., Plan]
    """What the tabs' agents replan with: the server's `PlanBatcher.sample`, or `sample_plans`
    under `plan_lock` with --no-batch-replans."""
    make_recorder: Callable[..., RerunRecorder]
    """Opens a recorder of this world at a path, with a recording name."""
    rollouts_dir: Path
    recordings_dir: Path
    recorder: RerunRecorder | None = None
    """The server-wide `--record` file, if any."""
    language: EndpointConfig = field(default_factory=EndpointConfig)
    """The language model the "Describe the goal" box asks (`--llm-base-url`)."""


class Playground:
    """A running viser server with the shared model and a session per connected client."""

    def __init__(self, config: PlaygroundConfig) -> None:
        from playground.views import view_for

        config.check()
        self.config = config
        world = get_world(config.scene)
        import torch

        torch.set_num_threads(config.threads or default_threads())
        self.sessions: dict[int, Session] = {}
        self.served = {"sessions": 0, "replans run": 0, "superseded": 0, "errors shown": 0}
        """What the sessions closed so far did (`summary()` adds the open ones)."""
        self._stopped = False
        self._replan_ms: deque[float] = deque(maxlen=100_000)
        """The closed tabs' latest replan latencies (ms), bounded so a long-running server does not
        grow with them; `summary()` adds the open ones'."""
        self._plan_lock = threading.Lock()  # one model call at a time, whichever scene
        self.device = resolve_device(config.device)
        self.batcher = PlanBatcher(lock=self._plan_lock) if config.batch_replans else None
        self._models: dict[str, Shared] = {}
        self._models_lock = threading.Lock()
        self.shared = self.shared_for(config.scene)
        """The launch scene's models (`--scene`), loaded before the server starts."""
        if config.record:
            try:
                name = f"playground session {time.strftime('%Y-%m-%d %H:%M')}"
                self.shared.recorder = self.shared.make_recorder(Path(config.record), name)
                print(f"recording the session to {config.record}")
            except DogError as e:
                print(f"warning: {e}; the playground runs without recording", file=sys.stderr)
        view = view_for(world)
        self.server = viser.ViserServer(host=config.host, port=config.port, label=view.label)
        self.server.scene.configure_default_lights(cast_shadow=config.shadows)
        view.frame_camera(self.server.initial_camera, world)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._trim = PeriodicTrim()

    def shared_for(self, scene: str) -> Shared:
        """The models of `scene`, loaded on first use and kept (a DogError if it has none).
        `--checkpoint` applies to the launch scene; `--record` records the launch scene's tabs."""
        with self._models_lock:
            if scene in self._models:
                return self._models[scene]
            world = get_world(scene)
            config = self.config
            own = config.checkpoint if config.checkpoint and scene == config.scene else None
            directory = own or world.scene.playground_checkpoint_dir
            hint = TRAIN_HINT.format(scene=scene, dataset=world.scene.default_dataset_id, out=directory)
            planner, executor = load_models(directory, hint, self.device)
            world.scene.check_model(directory, planner, executor)

            def make_recorder(path: Path, name: str, blueprint=True, world=world, planner=planner) -> RerunRecorder:
                return world.recorder(path, planner.checkpoint_id, name, blueprint=blueprint)

            shared = self._models[scene] = Shared(
                world=world,
                planner=planner,
                executor=executor,
                plan_lock=self._plan_lock,
                sampler=self.batcher.sample if self.batcher is not None else self._one_at_a_time,
                make_recorder=make_recorder,
                rollouts_dir=Path(config.rollouts_dir),
                recordings_dir=Path(config.recordings_dir),
                language=config.language(),
            )
            return shared

    def scenes(self) -> tuple[str, ...]:
        """What a tab's Scene dropdown offers: every shipped scene, and the launch one."""
        names = shipped_scenes()
        return tuple(names if self.config.scene in names else [self.config.scene, *names])

    def _open(self, client: viser.ClientHandle, shared: Shared) -> Session:
        """Draw `shared`'s world into this tab and give it a session there."""
        from playground.views import view_for

        view_for(shared.world).draw_world(client.scene, shared.world)
        session = Session(client, shared, scenes=self.scenes(), on_switch=self.switch)
        self.sessions[client.client_id] = session
        self._callers_changed()
        return session

    def _callers_changed(self) -> None:
        """One tab plans on its own thread; two or more share network calls through the batcher."""
        if self.batcher is not None:
            self.batcher.solo = len(self.sessions) <= 1

    def _connect(self, client: viser.ClientHandle) -> None:
        self._open(client, self.shared)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        session = self.sessions.pop(client.client_id, None)
        self._callers_changed()
        if session is not None:
            self._retire(session)

    def switch(self, session: Session, scene: str) -> None:
        """Move a tab to another scene: its models (loaded once), its world drawn and framed, the
        sampler settings the user changed kept where the new panel has them. Anything that goes
        wrong is one notification, and the tab stays (or goes back) where it was."""
        from playground.views import view_for

        client, old = session.client, session.shared
        try:
            shared = self.shared_for(scene)
        except Exception as e:  # noqa: BLE001 - a bad switch never kills the server
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            client.add_notification("Scene not switched", f"{scene}: {msg}", auto_close_seconds=8.0, color="red")
            session.scene_choice.value = session.world.scene.name
            return
        kept = session.changed_settings()
        self._retire(session)
        if self.sessions.get(client.client_id) is not session:
            return  # the tab closed meanwhile
        client.scene.remove_click_callback("all")
        client.scene.remove_rect_select_callback("all")
        client.scene.reset()
        client.gui.reset()
        try:
            new = self._open(client, shared)
        except Exception as e:  # noqa: BLE001 - e.g. a world that cannot build its episodes
            client.scene.remove_click_callback("all")
            client.scene.remove_rect_select_callback("all")
            client.scene.reset()
            client.gui.reset()
            new, shared = self._open(client, old), old
            client.add_notification("Scene not switched", f"{scene}: {e}", auto_close_seconds=8.0, color="red")
        frame = view_for(shared.world).frame_camera
        frame(client.camera, shared.world)
        # and again once the page has rebuilt its scene: the browser answered the first framing
        # with the camera it still had (the hopper kept the maze's top-down view)
        threading.Timer(REFRAME_S, lambda: new.closed or frame(client.camera, shared.world)).start()
        applied = new.apply_settings(kept)
        if applied:
            client.add_notification(
                "Scene", f"{shared.world.scene.name}; kept: {', '.join(applied)}", auto_close_seconds=4.0
            )

    def _retire(self, session: Session) -> None:
        """Close a session (a tab closed, switched scene, or the server stops) and count its work."""
        if session.closed:
            return
        session.close()
        for key, value in session_counts(session).items():
            self.served[key] += value
        self._replan_ms.extend(session.replan_ms)
        trim()  # what the tab held goes back to the system, not to malloc's heaps

    def summary(self) -> str:
        """One line on what every tab since the start did: the server prints it when it stops."""
        totals = dict(self.served)
        latencies = list(self._replan_ms)
        for s in list(self.sessions.values()):
            if not s.closed:
                for key, value in session_counts(s).items():
                    totals[key] += value
                latencies += list(s.replan_ms)
        line = ", ".join(f"{key} {value}" for key, value in totals.items())
        if latencies:
            p50, p95 = np.percentile(latencies, [50, 95])
            line += f", replan ms p50={p50:.0f} p95={p95:.0f}"
        if self.batcher is not None:
            line += f", replans batched {self.batcher.requests}, network calls {self.batcher.calls}"
        return line

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        """Close every session (flushing its files), the shared recording, then the server (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        for s in list(self.sessions.values()):
            self._retire(s)
        if self.shared.recorder is not None:
            self.shared.recorder.close()
        if self.batcher is not None:
            self.batcher.close()
        self._trim.stop()
        self.server.stop()

    def _one_at_a_time(self, *args, **kwargs) -> Plan:
        """`sample_plans` under the plan lock: each tab's replan its own network call."""
        with self._plan_lock:
            return sample_plans(*args, **kwargs)


def session_counts(session: Session) -> dict[str, int]:
    return {
        "sessions": 1,
        "replans run": session.worker.ran,
        "superseded": session.worker.superseded,
        "errors shown": session.errors_shown,
    }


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
        print(f"served: {app.summary()}", flush=True)
        if app.shared.recorder is not None:
            print(f"session recorded to {app.shared.recorder.path}", flush=True)
