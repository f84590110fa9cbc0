"""Rollouts and sessions recorded to rerun `.rrd` files, so any run can be opened and replayed.

One `RerunRecorder` writes one file, for any world: the world's `RecordingView` says how its
static scene, a state and a plan distribution are drawn; the recorder adds what every world
shares. It holds several episodes side by side, each under its own name, so they compare in one
viewer:

    /world/...                           the world's static scene (floor, walls) from its view
    /world/obstacles                     solid obstacles (re-logged on every edit)
    /world/<episode>/...                 the agent (maze: point and trail; hopper: body) per env step
    /world/<episode>/plans, ...          every replan's N plans coloured by energy, the chosen one
    /energy/<episode>/total, /<term>     the chosen plan's energies, per env step
    /speed/<episode>, /action/<episode>  per env step (and other plots the view adds)
    /planning/<episode>/latency_ms       per replan; /planning/<episode>/replan: the goal spec
                                         and sampler settings in force (text)
    /events/<episode>                    goal changes, obstacle edits, arrivals, errors (text log)

Timelines: `step` (env steps of the episode) and `sim_time`. The scene, checkpoint and code
version are recording properties; the default blueprint puts the 3D view beside the energy and
speed plots. Writes go through rerun's file sink; `flush()` makes everything logged so far
readable (a process killed later leaves a file readable up to there). A disk error surfaces as a
`RecordingError` from the next flush, after which the recorder turns itself off: callers report
it and carry on without recording.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from dog_core.errors import DogError
from dog_core.models.checkpoint import code_version
from dog_core.shapes import Box, Circle, Shape

APPLICATION_ID = "dog_playground"


class RecordingError(DogError):
    """The recording could not be written (bad path, full disk); the run itself goes on."""


def _rr():
    import rerun

    return rerun


def energy_colors(energy: np.ndarray) -> np.ndarray:
    """Per-plan RGB (uint8) from energies: low = yellow, high = purple (viridis); non-finite purple."""
    import matplotlib

    e = np.where(np.isfinite(energy), energy, np.nan)
    if not np.isfinite(e).any():
        return np.tile(np.array([[68, 1, 84]], np.uint8), (len(e), 1))
    lo, hi = np.nanmin(e), np.nanmax(e)
    t = np.zeros_like(e) if not hi > lo else (e - lo) / (hi - lo)
    rgb = matplotlib.colormaps["viridis"](1.0 - np.nan_to_num(t, nan=1.0))[:, :3]
    return (rgb * 255).astype(np.uint8)


def default_blueprint():
    """The 3D world beside the energies and speed over time, with the event log under them."""
    rrb = _rr().blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="/world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="energy", origin="/energy"),
                rrb.TimeSeriesView(name="speed (m/s)", origin="/speed"),
                rrb.TextLogView(name="events", origin="/events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RecordingView(Protocol):
    """How one world is drawn in a recording. Called with the recorder's lock held."""

    def log_static(self, rec) -> None:
        """The static scene, logged once (`static=True`) to the `rerun.RecordingStream` `rec`."""

    def log_state(self, rec, episode: str, state: np.ndarray) -> None:
        """The agent of `episode` at one env step (the stream's time is set)."""

    def log_plans(self, rec, episode: str, plans: np.ndarray, energy: np.ndarray, chosen: int) -> None:
        """One replan's N plans [N, H, D], coloured by `energy`, and the chosen one."""

    def new_episode(self, episode: str) -> None:
        """Forget what the view remembers of `episode` (a reset)."""

    def end_episode(self, rec, episode: str) -> None:
        """Log whatever the view held back of `episode` (a trail logged every few steps)."""


def _check_writable(path: Path) -> None:
    """Fail now, with the reason, rather than in rerun's writer thread later."""
    if path.is_dir():
        raise RecordingError(f"cannot record to {path}: it is a directory")
    parent = path.parent
    if not parent.is_dir():
        raise RecordingError(f"cannot record to {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise RecordingError(f"cannot record to {path}: not writable")


IDLE_STREAMS_KEPT = 16
"""Closed recorders' rerun streams kept for the next recorders (more than the playground has open)."""
_idle_streams: list = []
_idle_lock = threading.Lock()


def _take_stream():
    """A rerun `RecordingStream` for a new file: an idle one if any, else a new one. Why reuse:
    rerun 0.41 keeps what a stream logged after the stream is deleted (~2 MB per playground
    rollout: a server making a file per Run grew 1 GB in ten minutes), while one stream moved to
    file after file with `save` stays flat (docs/benchmarks.md, "Soak"). Files written by one
    stream share its recording id, which only matters when a viewer opens two of them at once."""
    with _idle_lock:
        if _idle_streams:
            return _idle_streams.pop()
    rr = _rr()
    return rr.RecordingStream(APPLICATION_ID, send_properties=True, batcher_config=file_batching(rr))


def file_batching(rr):
    """Chunks gathered for 2 s (rerun's default: 0.2 s) before they go to the file. Every chunk
    carries its own schema (~2 KB): a door episode's 30 posed bodies and plots in 0.2 s chunks of
    a few rows each made 3.9 MB a recorded episode, most of it that overhead (docs/recordings.md).
    `flush()` still writes everything logged so far."""
    import datetime

    return rr.ChunkBatcherConfig(flush_tick=datetime.timedelta(seconds=2), flush_num_bytes=8 * 2**20)


def _give_back_stream(rec) -> None:
    with _idle_lock:
        if len(_idle_streams) < IDLE_STREAMS_KEPT:
            _idle_streams.append(rec)


class RerunRecorder:
    """Writes episodes, replans and events of a scene to one `.rrd` file (thread-safe)."""

    def __init__(
        self,
        path: str | Path,
        *,
        scene: str,
        checkpoint: str,
        view: RecordingView,
        dt: float,
        obstacles: Sequence[Shape] = (),
        recording_name: str | None = None,
        blueprint: bool = True,
    ) -> None:
        """`view`: the world's drawing (its `World.recorder` builds one); `dt`: seconds per env step;
        `blueprint`: write the default layout into the file. The playground's per-rollout files go
        without: rerun 0.41 keeps ~1.6 MB of every blueprint sent, one file per Run (the viewer then
        lays the file out by its own heuristics)."""
        rr = _rr()
        self.path = Path(path)
        _check_writable(self.path)
        self._lock = threading.Lock()
        self.view, self.dt = view, float(dt)
        self.failed: str | None = None
        self._closed = False
        self.rec = _take_stream()
        try:
            self.rec.save(str(self.path), default_blueprint=default_blueprint() if blueprint else None)
        except RuntimeError as e:
            raise RecordingError(f"cannot record to {self.path}: {e}") from None
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self.rec.send_property(
            "dog", rr.AnyValues(scene=scene, checkpoint=checkpoint, code_version=code_version(), dt=self.dt)
        )
        self.view.log_static(self.rec)
        if obstacles:
            self.log_obstacles(obstacles, step=0, episode=None)
        self.flush()

    # -- per step / per replan -----------------------------------------------------------------
    def _at(self, step: int) -> None:
        self.rec.set_time("step", sequence=int(step))
        self.rec.set_time("sim_time", duration=float(step) * self.dt)

    def log_step(
        self,
        episode: str,
        step: int,
        state: np.ndarray,
        action: np.ndarray | None,
        energies: Mapping[str, float] | None = None,
    ) -> None:
        """The agent after env step `step` (0: the start), its action and the plan's energies."""
        if not self.active:
            return
        rr = _rr()
        with self._lock:
            self._at(step)
            self.view.log_state(self.rec, episode, np.asarray(state, np.float64))
            if action is not None:
                self.rec.log(f"action/{episode}", rr.Scalars(np.asarray(action, np.float64)))
            for name, value in (energies or {}).items():
                self.rec.log(f"energy/{episode}/{name.replace('#', '_')}", rr.Scalars(float(value)))

    def end_episode(self, episode: str, step: int) -> None:
        """Log what the view held back of the episode at its last step (a trail logged every few steps)."""
        if not self.active:
            return
        with self._lock:
            self._at(step)
            self.view.end_episode(self.rec, episode)

    def log_replan(
        self,
        episode: str,
        step: int,
        plans: np.ndarray,
        energy: np.ndarray,
        chosen: int,
        goal_spec: str,
        settings: str,
        latency_ms: float,
    ) -> None:
        """One replan: all N plans [N, H, D] coloured by energy, the chosen one, what shaped them."""
        if not self.active:
            return
        rr = _rr()
        with self._lock:
            self._at(step)
            self.view.log_plans(self.rec, episode, np.asarray(plans), np.asarray(energy), int(chosen))
            self.rec.log(f"planning/{episode}/latency_ms", rr.Scalars(float(latency_ms)))
            self.rec.log(
                f"planning/{episode}/replan",
                rr.TextLog(f"goal: {goal_spec or '(none)'} | {settings} | {latency_ms:.0f} ms", level="DEBUG"),
            )

    def log_event(self, episode: str, step: int, text: str, level: str = "INFO") -> None:
        """A goal change, obstacle edit, arrival or error, as a text log entry."""
        if not self.active:
            return
        with self._lock:
            self._at(step)
            self.rec.log(f"events/{episode}", _rr().TextLog(text, level=level))

    def log_obstacles(
        self, obstacles: Sequence[Shape], step: int, episode: str | None = "session", where: str = "world/obstacles"
    ) -> None:
        """The solid obstacles now in the world (an empty list clears them), under `where`."""
        if not self.active:
            return
        rr = _rr()
        circles = [s for s in obstacles if isinstance(s, Circle)]
        boxes = [s for s in obstacles if isinstance(s, Box)]
        with self._lock:
            self._at(step)
            self.rec.log(
                f"{where}/circles",
                rr.Cylinders3D(
                    lengths=[0.4] * len(circles),
                    radii=[c.r for c in circles],
                    centers=[(c.cx, c.cy, 0.0) for c in circles],
                    colors=[(204, 51, 51)],
                    fill_mode="solid",
                ),
            )
            self.rec.log(
                f"{where}/boxes",
                rr.Boxes3D(
                    centers=[((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2, 0.0) for b in boxes],
                    half_sizes=[((b.x1 - b.x0) / 2, (b.y1 - b.y0) / 2, 0.2) for b in boxes],
                    colors=[(204, 51, 51)],
                    fill_mode="solid",
                ),
            )
        if episode is not None and obstacles is not None:
            self.log_event(episode, step, "obstacles: " + (" ; ".join(s.to_spec() for s in obstacles) or "none"))

    def new_trail(self, episode: str) -> None:
        """Start `episode` afresh (a reset): the view forgets its trail."""
        with self._lock:
            self.view.new_episode(episode)

    # -- durability ----------------------------------------------------------------------------
    def flush(self) -> None:
        """Make everything logged so far readable from the file; RecordingError on a disk error."""
        if not self.active:
            return
        try:
            self.rec.flush(timeout_sec=10.0)
        except RuntimeError as e:
            self.failed = f"recording to {self.path} stopped: {e}"
            raise RecordingError(self.failed) from None

    def close(self) -> None:
        """Flush and close the file (idempotent); never raises, a failure stays in `failed`."""
        try:
            self.flush()
        except RecordingError:
            pass
        if not self._closed and not self.failed:
            self.rec.disconnect()  # the file is complete; the stream serves the next recorder
            _give_back_stream(self.rec)
        self._closed = True

    @property
    def active(self) -> bool:
        """Still writing: not closed and no disk error so far."""
        return self.failed is None and not self._closed


def scene_recorder(
    path: str | Path, scene, view: RecordingView, checkpoint: str, recording_name: str, obstacles=(), blueprint=True
):
    """A recorder of `scene` (a `Scene`: its name and dt) drawn through the world's `view`."""
    return RerunRecorder(
        path,
        scene=scene.name,
        checkpoint=checkpoint,
        view=view,
        dt=scene.dt,
        recording_name=recording_name,
        obstacles=obstacles,
        blueprint=blueprint,
    )
