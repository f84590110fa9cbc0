"""Run / Pause / Reset of a session, for every world: a thread that steps the session's
world in real time (one env step per env dt of wall time) until paused, reset or told to stop.

A session mixes this in and provides `state`, `env_step`, `sim_time`, `recording`, `status`,
`last_plan` (the plan followed, if any), `closed` (the tab is gone), `settings()`, `refresh()`, `show_error()`,
`rollout_changed()` (Run began or the rollout ended: the page's buttons and status), and three hooks:
`_replay_started(plan)` / `_replay_finished(path)` (the page's own copy of the rollout, for replay),
`_rollout_goal()` (the goal spec and obstacles the recording notes at Run), `_step_rollout()` (one
env step; a reason to stop, e.g. "fell", or None) and `_reset_world()` (back to the start state).
"""

from __future__ import annotations

import threading
import time

import viser

MAX_BEHIND_S = 0.05
"""How far the simulation may fall behind the wall clock before it stops counting the debt: a
robot slowed by its planner goes on at real time, not faster, once plans come quickly again."""
SECONDS_X = {"x": viser.uplot.Scale(time=False)}
"""The `scales` of every live plot: its x axis is the rollout's time in seconds, which uPlot would
otherwise read as UNIX timestamps (the axis said 1970)."""


class RolloutControls:
    running: bool = False
    _stop_reason: str = "paused"
    _rollout_thread: threading.Thread | None = None

    def run(self) -> None:
        if self.running:
            return
        spec, obstacles = self._rollout_goal()
        plan = self.last_plan
        self.recording.start_rollout(self.env_step, self.state, spec, obstacles, plan, self.settings().describe())
        self._replay_started(plan)
        self._stop_reason = "paused"
        self.running = True
        self._rollout_thread = threading.Thread(target=self._rollout_loop, daemon=True)
        self._rollout_thread.start()
        self.rollout_changed()

    def pause(self) -> None:
        self.running = False

    def stop_rollout(self, reason: str) -> None:
        """Stop the rollout thread (if any) and wait for it to end its recording."""
        self._stop_reason = reason
        self.running = False
        if self._rollout_thread is not None:
            self._rollout_thread.join(timeout=5.0)

    def reset(self) -> None:
        self.stop_rollout("reset")
        self.recording.event(self.env_step, "reset")
        self.recording.new_episode()
        self._reset_world()
        self.recording.step(0, self.state, None, {})
        self.refresh()

    def _rollout_loop(self) -> None:
        t_start = time.perf_counter() - self.sim_time
        try:
            while self.running:
                reason = self._step_rollout()
                if reason is not None:
                    self._stop_reason = reason
                    self.running = False
                    break
                lag = self.sim_time - (time.perf_counter() - t_start)
                if lag > 0:
                    time.sleep(lag)
                elif lag < -MAX_BEHIND_S:  # slowed (waiting for plans): never race to catch up
                    t_start = time.perf_counter() - self.sim_time
        except BaseException as e:  # noqa: BLE001 - report, never crash the server
            self._stop_reason = f"error: {e}"
            self.show_error(e)
            self.running = False
        finally:
            path = self.recording.end_rollout(self.env_step, self._stop_reason)
            self._replay_finished(path)
            self.rollout_changed()
            if path is not None and not self.closed:
                self.status.say(note=f"rollout saved: {path}")
