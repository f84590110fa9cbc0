"""A running robot in lockstep with its planner, as `evaluate`'s loop, and the real-time factor
the status line shows.

A session mixes this in and provides `agent`, `worker` (its `LatestWins`), `request_plan()`,
`closed`, `env_step`, `sim_time`, `dt` and `status`. The rollout calls `_await_plan` when a
replan is due and `_say_running` every few steps; the planning job notifies `_planned` when it
has followed a plan or ended.
"""

from __future__ import annotations

import threading
import time

from dog_core.errors import DogError
from dog_core.planning.agent import Agent

SLOWED_BELOW = 0.95
"""The real-time factor under which the status line says the robot is slowed, and why."""
PLAN_WAIT_S = 60.0
"""How long a running robot waits for a due plan before the rollout stops with an error."""


class Lockstep:
    def _init_lockstep(self) -> None:
        self._planned = threading.Condition()
        """Notified when a plan is followed or a planning job ends (what a waiting rollout waits for)."""
        self._restart_timing()

    def _restart_timing(self) -> None:
        """A new run: its own real-time factor and waiting time (the last run's stay readable until then)."""
        self._rtf_mark: tuple[float, int, float] | None = None
        self._rtf: float | None = None
        self._wait_share = 0.0
        self._waited_s = 0.0
        """Wall seconds the rollout has spent waiting for due plans (the status line's "slowed")."""

    def _await_plan(self, agent: Agent, t: int, live) -> bool:
        """Lockstep with the planner, as `evaluate`'s loop: a replan due at step t is planned from
        the state at t and followed from t before the step is taken, so the robot never runs on a
        plan older than the world's replan interval (the page slows down instead, and says so).
        Returns False if the rollout stopped, or the agent changed (Reset), while it waited."""
        t0 = time.perf_counter()
        self.request_plan()
        deadline = t0 + PLAN_WAIT_S
        while agent.replan_due(t):
            if not live() or self.closed or self.agent is not agent:
                return False
            if time.perf_counter() > deadline:
                raise DogError(f"no plan for step {t} after {PLAN_WAIT_S:.0f} s")
            if not self.worker.busy:  # the job ended without following (superseded, or an error shown)
                self.request_plan()
            with self._planned:  # woken by the plan (not polled: polling took the planner's GIL)
                self._planned.wait_for(lambda: not agent.replan_due(t) or not self.worker.busy, timeout=0.05)
        self._waited_s += time.perf_counter() - t0
        return True

    def _say_running(self) -> None:
        """The robot's part of the status line while running: the step, the sim time, the
        real-time factor (sim seconds per wall second, smoothed over the last few updates) and,
        below real time, the share of the wall time spent waiting for plans."""
        now, step, waited = time.perf_counter(), self.env_step, self._waited_s
        mark, self._rtf_mark = self._rtf_mark, (now, step, waited)
        if mark is not None and step > mark[1] and now > mark[0]:
            rtf = (step - mark[1]) * self.dt / (now - mark[0])
            wait = (waited - mark[2]) / (now - mark[0])
            if self._rtf is None:
                self._rtf, self._wait_share = rtf, wait
            else:
                self._rtf, self._wait_share = 0.7 * self._rtf + 0.3 * rtf, 0.7 * self._wait_share + 0.3 * wait
        line = f"running: step {step}, {self.sim_time:.2f} s"
        if self._rtf is not None:
            line += f", {self._rtf:.2f}x real time"
            if self._rtf < SLOWED_BELOW:
                line += f" (slowed: {100 * self._wait_share:.0f}% of the time waiting for plans)"
        self.status.say(robot=line)
