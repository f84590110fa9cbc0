"""What one tab records to rerun: every rollout to its own file, plus the session when asked.

Three kinds of recorder can be live at once, and every event goes to each of them:
- the server's `--record PATH.rrd` (shared by all tabs; this tab's episodes under `tab<id>/...`);
- the tab's Record toggle: a new timestamped file under the recordings folder, offered for
  download when the toggle is switched off;
- the current rollout (Run until Pause, arrival, Reset or an error): always written, to
  `<rollouts>/<time>_tab<id>_<n>.rrd`, and closed (flushed) when the rollout ends.
A recorder that fails (unwritable folder, full disk) is dropped with one message to the user;
the session goes on.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from dog_core.errors import DogError
from dog_core.planning.guided import Plan
from dog_core.recording import RecordingError, RerunRecorder
from dog_core.shapes import Shape


def timestamp() -> str:
    return time.strftime("%Y%m%d-%H%M%S")


class SessionRecording:
    """Fans a session's steps, replans and events out to its live recorders."""

    def __init__(
        self,
        tab: int,
        make_recorder: Callable[..., RerunRecorder],
        shared: RerunRecorder | None,
        rollouts_dir: Path,
        recordings_dir: Path,
        on_error: Callable[[str], None],
    ) -> None:
        self.tab, self._make, self._on_error = tab, make_recorder, on_error
        self.rollouts_dir, self.recordings_dir = Path(rollouts_dir), Path(recordings_dir)
        self._lock = threading.Lock()
        self._shared = shared
        self._toggle: RerunRecorder | None = None
        self._rollout: RerunRecorder | None = None
        self._rollouts = 0
        self.episode = 0
        self.last_rollout_path: Path | None = None

    # -- which recorders, under which names -----------------------------------------------------
    def _targets(self) -> list[tuple[RerunRecorder, str]]:
        ep = f"episode_{self.episode:03d}"
        out = []
        if self._shared is not None and self._shared.active:
            out.append((self._shared, f"tab{self.tab}/{ep}"))
        if self._toggle is not None and self._toggle.active:
            out.append((self._toggle, ep))
        if self._rollout is not None and self._rollout.active:
            out.append((self._rollout, "rollout"))
        return out

    def _each(self, fn: Callable[[RerunRecorder, str], None]) -> None:
        with self._lock:
            targets = self._targets()
        for rec, name in targets:
            try:
                fn(rec, name)
            except (RecordingError, RuntimeError, OSError) as e:
                rec.failed = rec.failed or f"recording to {rec.path} stopped: {e}"
                self._on_error(rec.failed)

    def _open(self, path: Path, name: str, blueprint: bool = True) -> RerunRecorder | None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            return self._make(path, name, blueprint=blueprint)
        except (DogError, OSError) as e:
            self._on_error(f"not recording: {e}")
            return None

    # -- what happens in the session -----------------------------------------------------------
    def step(self, step: int, state: np.ndarray, action: np.ndarray | None, energies: dict[str, float]) -> None:
        self._each(lambda r, n: r.log_step(n, step, state, action, energies))

    def replan(self, step: int, plan: Plan, goal_spec: str, settings: str) -> None:
        c = int(plan.chosen[0])
        self._each(
            lambda r, n: r.log_replan(
                n, step, plan.plans[0], plan.energy[0], c, goal_spec, settings, plan.seconds * 1000
            )
        )

    def event(self, step: int, text: str, level: str = "INFO") -> None:
        self._each(lambda r, n: r.log_event(n, step, text, level))

    def obstacles(self, step: int, shapes: Sequence[Shape]) -> None:
        self._each(lambda r, n: r.log_obstacles(shapes, step, episode=n))

    def new_episode(self) -> None:
        """A reset: later steps go to the next episode name (step numbers restart at 0)."""
        with self._lock:
            self.episode += 1

    # -- rollouts ------------------------------------------------------------------------------
    def start_rollout(
        self,
        step: int,
        state: np.ndarray,
        goal_spec: str,
        obstacles: Sequence[Shape],
        plan: Plan | None = None,
        settings: str = "",
    ) -> None:
        """Open this rollout's own file and log where it starts from and the plan in force."""
        self._rollouts += 1
        path = self.rollouts_dir / f"{timestamp()}_tab{self.tab}_{self._rollouts:03d}.rrd"
        rec = self._open(path, f"rollout {self._rollouts} (tab {self.tab})", blueprint=False)  # one per Run
        with self._lock:
            self._rollout = rec
        if rec is not None:
            rec.log_step("rollout", step, state, None)
            rec.log_obstacles(obstacles, step, episode="rollout")
            rec.log_event("rollout", step, f"rollout starts; goal: {goal_spec or '(none)'}")
            if plan is not None:
                c = int(plan.chosen[0])
                lat = plan.seconds * 1000
                rec.log_replan("rollout", step, plan.plans[0], plan.energy[0], c, goal_spec, settings, lat)
        self.event(step, "run")

    def end_rollout(self, step: int, why: str) -> Path | None:
        """Close the rollout's file and flush the others; returns the rollout file's path."""
        self.event(step, f"rollout ends: {why}")
        with self._lock:
            rec, self._rollout = self._rollout, None
            others = [r for r in (self._shared, self._toggle) if r is not None and r.active]
        path = None
        if rec is not None:
            rec.end_episode("rollout", step)
            rec.close()
            if rec.failed:
                self._on_error(rec.failed)
            else:
                path = self.last_rollout_path = rec.path
        for r in others:
            try:
                r.flush()
            except RecordingError as e:
                self._on_error(str(e))
        return path

    # -- the Record toggle ---------------------------------------------------------------------
    @property
    def toggled(self) -> RerunRecorder | None:
        return self._toggle

    def start_toggle(self) -> Path | None:
        path = self.recordings_dir / f"session_{timestamp()}_tab{self.tab}.rrd"
        rec = self._open(path, f"session (tab {self.tab})")
        with self._lock:
            self._toggle = rec
        return rec.path if rec is not None else None

    def stop_toggle(self) -> Path | None:
        """Close the toggled recording; its path if it was written whole."""
        with self._lock:
            rec, self._toggle = self._toggle, None
        if rec is None:
            return None
        rec.close()
        if rec.failed:
            self._on_error(rec.failed)
            return None
        return rec.path

    def close(self, step: int) -> None:
        """Flush and close this tab's own files (the server closes the shared one)."""
        if self._rollout is not None:
            self.end_rollout(step, "session closed")
        self.stop_toggle()
        if self._shared is not None:
            try:
                self._shared.flush()
            except RecordingError:
                pass
