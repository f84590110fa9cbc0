"""Rollouts and sessions recorded to rerun `.rrd` files, so any run can be opened and replayed.

One `RerunRecorder` writes one file. It holds several episodes side by side, each under its own
name, so they compare in one viewer:

    /world/floor, /world/walls           static 3D boxes from the MuJoCo model
    /world/obstacles                     solid obstacles (re-logged on every edit)
    /world/<episode>/agent, .../trail    the agent's position per env step and its growing trail
    /world/<episode>/plans, .../chosen   every replan's N plans coloured by energy, the chosen one
    /energy/<episode>/total, /<term>     the chosen plan's energies, per env step
    /speed/<episode>, /action/<episode>  per env step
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

import mujoco
import numpy as np

from dog_core.errors import DogError
from dog_core.models.checkpoint import code_version
from dog_core.shapes import Box, Circle, Shape

APPLICATION_ID = "dog_playground"
DT = 0.01
WORLD_Z = 0.0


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


def _world_boxes(model: mujoco.MjModel, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """Centres and half sizes of the model's box geoms named `prefix*`."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    centres, halves = [], []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(prefix) and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            centres.append(data.geom_xpos[g].copy())
            halves.append(model.geom_size[g].copy())
    return np.array(centres, np.float32).reshape(-1, 3), np.array(halves, np.float32).reshape(-1, 3)


def _check_writable(path: Path) -> None:
    """Fail now, with the reason, rather than in rerun's writer thread later."""
    if path.is_dir():
        raise RecordingError(f"cannot record to {path}: it is a directory")
    parent = path.parent
    if not parent.is_dir():
        raise RecordingError(f"cannot record to {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise RecordingError(f"cannot record to {path}: not writable")


class RerunRecorder:
    """Writes episodes, replans and events of a scene to one `.rrd` file (thread-safe)."""

    def __init__(
        self,
        path: str | Path,
        *,
        scene: str,
        checkpoint: str,
        model: mujoco.MjModel,
        bounds: tuple[float, float, float, float],
        obstacles: Sequence[Shape] = (),
        recording_name: str | None = None,
        trail_every: int = 1,
    ) -> None:
        """`trail_every`: env steps between re-logs of an episode's growing trail (its data grows
        with the square of the episode length: batch evaluations use 10)."""
        rr = _rr()
        self.path = Path(path)
        _check_writable(self.path)
        self._lock = threading.Lock()
        self.trail_every = max(1, int(trail_every))
        self._trails: dict[str, list[tuple[float, float]]] = {}
        self.failed: str | None = None
        self._closed = False
        self.rec = rr.RecordingStream(APPLICATION_ID, send_properties=True)
        try:
            self.rec.save(str(self.path), default_blueprint=default_blueprint())
        except RuntimeError as e:
            raise RecordingError(f"cannot record to {self.path}: {e}") from None
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self.rec.send_property(
            "dog", rr.AnyValues(scene=scene, checkpoint=checkpoint, code_version=code_version(), dt=DT)
        )
        x0, y0, x1, y1 = bounds
        self.rec.log(
            "world/floor",
            rr.Boxes3D(
                centers=[((x0 + x1) / 2, (y0 + y1) / 2, -0.11)],
                half_sizes=[((x1 - x0) / 2, (y1 - y0) / 2, 0.01)],
                colors=[(60, 80, 100)],
                fill_mode="solid",
            ),
            static=True,
        )
        centres, halves = _world_boxes(model, "wall_")
        self.rec.log(
            "world/walls",
            rr.Boxes3D(centers=centres, half_sizes=halves, colors=[(178, 128, 77)], fill_mode="solid"),
            static=True,
        )
        if obstacles:
            self.log_obstacles(obstacles, step=0, episode=None)
        self.flush()

    # -- per step / per replan -----------------------------------------------------------------
    def _at(self, step: int) -> None:
        self.rec.set_time("step", sequence=int(step))
        self.rec.set_time("sim_time", duration=float(step) * DT)

    def log_step(
        self,
        episode: str,
        step: int,
        state: np.ndarray,
        action: np.ndarray | None,
        energies: Mapping[str, float] | None = None,
    ) -> None:
        """The agent after env step `step` (0: the start): point, trail, action, energies, speed."""
        if not self.active:
            return
        rr = _rr()
        x, y = float(state[0]), float(state[1])
        with self._lock:
            trail = self._trails.setdefault(episode, [])
            trail.append((x, y))
            self._at(step)
            self.rec.log(f"world/{episode}/agent", rr.Points3D([(x, y, WORLD_Z)], radii=0.1, colors=[(30, 100, 230)]))
            if len(trail) >= 2 and (len(trail) - 1) % self.trail_every == 0:
                self._log_trail(episode, trail)
            if len(state) >= 4:
                self.rec.log(f"speed/{episode}", rr.Scalars(float(np.hypot(state[2], state[3]))))
            if action is not None:
                self.rec.log(f"action/{episode}", rr.Scalars(np.asarray(action, np.float64)))
            for name, value in (energies or {}).items():
                self.rec.log(f"energy/{episode}/{name.replace('#', '_')}", rr.Scalars(float(value)))

    def _log_trail(self, episode: str, trail: list[tuple[float, float]]) -> None:
        pts = np.c_[np.array(trail, np.float32), np.full(len(trail), WORLD_Z + 0.01, np.float32)]
        self.rec.log(f"world/{episode}/trail", _rr().LineStrips3D([pts], radii=0.015, colors=[(90, 170, 255)]))

    def end_episode(self, episode: str, step: int) -> None:
        """Log the episode's whole trail at its last step (whatever `trail_every` skipped)."""
        if not self.active:
            return
        with self._lock:
            trail = self._trails.get(episode, [])
            if len(trail) >= 2:
                self._at(step)
                self._log_trail(episode, trail)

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
        xy = np.asarray(plans[..., :2], np.float32)
        strips = np.concatenate([xy, np.full((*xy.shape[:2], 1), WORLD_Z + 0.02, np.float32)], axis=-1)
        with self._lock:
            self._at(step)
            self.rec.log(
                f"world/{episode}/plans", rr.LineStrips3D(list(strips), radii=0.006, colors=energy_colors(energy))
            )
            self.rec.log(
                f"world/{episode}/chosen",
                rr.LineStrips3D([strips[chosen] + np.float32([0, 0, 0.005])], radii=0.02, colors=[(255, 255, 255)]),
            )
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
        """Start `episode`'s trail afresh (a reset)."""
        with self._lock:
            self._trails.pop(episode, None)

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
            self.rec.disconnect()
        self._closed = True

    @property
    def active(self) -> bool:
        """Still writing: not closed and no disk error so far."""
        return self.failed is None and not self._closed


class HopperRecorder(RerunRecorder):
    """The hopper's recordings: the body as capsule segments every step, the chosen plan as ghost
    poses and every plan's torso path at each replan, speed and height as plots.

    The observation has no forward position, so each episode's x is integrated from its vx
    (exact up to the trapezoid rule: the env's vx is the torso's own, clipped only beyond 10 m/s).
    """

    def __init__(
        self, path: str | Path, *, scene: str, checkpoint: str, model: mujoco.MjModel, dt: float, **kw
    ) -> None:
        from dog_core.envs.hopper_pose import HopperPoser

        self.dt = float(dt)
        self.poser = HopperPoser(model)
        self._x: dict[str, tuple[float, float]] = {}  # episode -> (x, last vx)
        super().__init__(path, scene=scene, checkpoint=checkpoint, model=model, bounds=(-2.0, -1.0, 60.0, 1.0), **kw)
        rr = _rr()
        self.rec.log(
            "world/floor",
            rr.Boxes3D(
                centers=[(29.0, 0.0, -0.01)], half_sizes=[(31.0, 1.0, 0.01)], colors=[(60, 80, 100)], fill_mode="solid"
            ),
            static=True,
        )

    def _at(self, step: int) -> None:
        self.rec.set_time("step", sequence=int(step))
        self.rec.set_time("sim_time", duration=float(step) * self.dt)

    def new_trail(self, episode: str) -> None:
        super().new_trail(episode)
        with self._lock:
            self._x.pop(episode, None)

    def _advance_x(self, episode: str, vx: float) -> float:
        x, last = self._x.get(episode, (0.0, None))
        if last is not None:
            x += 0.5 * (vx + last) * self.dt
        self._x[episode] = (x, vx)
        return x

    def log_step(self, episode, step, state, action, energies=None) -> None:
        if not self.active:
            return
        rr = _rr()
        state = np.asarray(state, np.float64)
        with self._lock:
            x = self._advance_x(episode, float(state[5]))
            segs = self.poser.segments(x, state)
            self._at(step)
            self.rec.log(
                f"world/{episode}/body", rr.LineStrips3D(list(segs), radii=self.poser.radii, colors=[(204, 153, 102)])
            )
            self.rec.log(f"speed/{episode}", rr.Scalars(float(state[5])))
            self.rec.log(f"height/{episode}", rr.Scalars(float(state[0])))
            if action is not None:
                self.rec.log(f"action/{episode}", rr.Scalars(np.asarray(action, np.float64)))
            for name, value in (energies or {}).items():
                self.rec.log(f"energy/{episode}/{name.replace('#', '_')}", rr.Scalars(float(value)))

    def end_episode(self, episode: str, step: int) -> None:
        pass  # no trail: the body is logged every step

    def log_replan(self, episode, step, plans, energy, chosen, goal_spec, settings, latency_ms) -> None:
        if not self.active:
            return
        rr = _rr()
        with self._lock:
            x0 = self._x.get(episode, (0.0, None))[0]
            vx = plans[..., 5].astype(np.float64)
            x = x0 + np.concatenate(
                [np.zeros((len(plans), 1)), np.cumsum(0.5 * (vx[:, 1:] + vx[:, :-1]) * self.dt, axis=1)], axis=1
            )
            torso = np.stack([x, np.zeros_like(x), plans[..., 0]], axis=-1).astype(np.float32)
            ghosts = self.poser.plan_segments(x0, plans[chosen], self.dt)
            self._at(step)
            self.rec.log(
                f"world/{episode}/plans", rr.LineStrips3D(list(torso), radii=0.004, colors=energy_colors(energy))
            )
            self.rec.log(
                f"world/{episode}/ghosts",
                rr.LineStrips3D(list(ghosts.reshape(-1, 2, 3)), radii=0.01, colors=[(255, 255, 255, 90)]),
            )
            self.rec.log(f"planning/{episode}/latency_ms", rr.Scalars(float(latency_ms)))
            self.rec.log(
                f"planning/{episode}/replan",
                rr.TextLog(f"goal: {goal_spec or '(none)'} | {settings} | {latency_ms:.0f} ms", level="DEBUG"),
            )
