"""Replay in the page: the Rollouts panel lists this tab's rollouts; choosing one plays it back in
the scene with a time slider (the robot, its trail and the plans in force at each replan), and a
button gives the exact `rerun` command that opens its .rrd.

The page keeps its own copy of each rollout as it runs (every state, the view's anchor, and the
Plan objects followed, which exist anyway), so playing back reads no file; only the last
`KEPT_ROLLOUTS` are kept. A session mixes this in and provides `client`, `view`, `dt`, `state`,
`env_step`, `running`, `last_plan`, `lock` and `_show_plan`.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import viser

LIVE = "(live)"
"""The Rollout dropdown's entry for the scene as it is now."""
KEPT_ROLLOUTS = 5
"""Rollouts a tab keeps for replay (a hopper rollout's plans are ~20 MB)."""


@dataclass
class RecordedRollout:
    """One rollout as the page saw it: a state and anchor per env step, the plans followed."""

    first_step: int
    states: list[np.ndarray] = field(default_factory=list)
    anchors: list = field(default_factory=list)
    plan_steps: list[int] = field(default_factory=list)
    """The env step (from the rollout's start) each plan in `plans` was followed from."""
    plans: list = field(default_factory=list)
    """(Plan, anchor) per replan."""
    path: Path | None = None
    label: str = ""

    def plan_at(self, k: int):
        """The (Plan, anchor) in force at the rollout's k-th state, or None before the first."""
        i = bisect.bisect_right(self.plan_steps, k) - 1
        return self.plans[i] if i >= 0 else None


def rerun_command(path: Path) -> str:
    """The command that opens a recording in rerun's viewer."""
    return f"rerun {Path(path).resolve()}"


class ReplayPanel:
    _recording_rollout: RecordedRollout | None = None
    replaying: RecordedRollout | None = None

    def _build_replay_panel(self) -> None:
        gui = self.client.gui
        self.rollouts: list[RecordedRollout] = []
        with gui.add_folder("Rollouts", expand_by_default=False):
            self.rollout_choice = gui.add_dropdown(
                "Rollout", (LIVE,), initial_value=LIVE, hint="play back one of this tab's rollouts (while paused)"
            )
            self.replay_slider = gui.add_slider(
                "Replay step", 0, 1, 1, 0, disabled=True, hint="env step of the chosen rollout to show"
            )
            self.rerun_button = gui.add_button(
                "Open in rerun", icon=viser.Icon.EXTERNAL_LINK, disabled=True, hint="the command that opens its .rrd"
            )
            self.replay_text = gui.add_markdown("")
        self.rollout_choice.on_update(lambda _: self._choose_rollout())
        self.replay_slider.on_update(lambda _: self._draw_replay())
        self.rerun_button.on_click(lambda _: self._show_rerun_command())

    # -- recording (the rollout thread and the planning worker) --------------------------------
    def _replay_started(self, plan) -> None:
        self.end_replay()
        with self.lock:
            rec = RecordedRollout(first_step=self.env_step)
            rec.states.append(self.state.copy())
            rec.anchors.append(self.view.anchor())
            if plan is not None:
                rec.plan_steps.append(0)
                rec.plans.append((plan, self.view.anchor()))
            self._recording_rollout = rec

    def _replay_step(self) -> None:
        rec = self._recording_rollout
        if rec is not None:
            with self.lock:
                rec.states.append(self.state.copy())
                rec.anchors.append(self.view.anchor())

    def _replay_plan(self, step: int, plan, anchor) -> None:
        rec = self._recording_rollout
        if rec is not None:
            with self.lock:
                rec.plan_steps.append(max(0, step - rec.first_step))
                rec.plans.append((plan, anchor))

    def _replay_finished(self, path: Path | None) -> None:
        rec, self._recording_rollout = self._recording_rollout, None
        if rec is None or len(rec.states) < 2:
            return
        rec.path = path
        n = len(self.rollouts) + 1 + getattr(self, "_dropped_rollouts", 0)
        rec.label = f"{n}: steps {rec.first_step}-{rec.first_step + len(rec.states) - 1}"
        self.rollouts.append(rec)
        if len(self.rollouts) > KEPT_ROLLOUTS:
            self.rollouts.pop(0)
            self._dropped_rollouts = getattr(self, "_dropped_rollouts", 0) + 1
        self.rollout_choice.options = (LIVE, *(r.label for r in self.rollouts))

    # -- playing back (GUI callbacks) -----------------------------------------------------------
    def _choose_rollout(self) -> None:
        label = self.rollout_choice.value
        rec = next((r for r in self.rollouts if r.label == label), None)
        if rec is None:
            self.end_replay()
            return
        if self.running:
            self.client.add_notification("Pause first", "a rollout plays back while paused.", auto_close_seconds=4.0)
            self.rollout_choice.value = LIVE
            return
        self.replaying = rec
        self.replay_slider.max, self.replay_slider.disabled = len(rec.states) - 1, False
        self.rerun_button.disabled = rec.path is None
        if self.replay_slider.value != 0:
            self.replay_slider.value = 0  # (draws it)
        else:
            self._draw_replay()

    def _draw_replay(self) -> None:
        rec = self.replaying
        if rec is None:
            return
        k = min(max(int(self.replay_slider.value), 0), len(rec.states) - 1)
        self.view.draw_replay(rec.states[k], rec.anchors[k], np.array(rec.states[: k + 1]), rec.anchors[: k + 1])
        in_force = rec.plan_at(k)
        if in_force is not None:
            self.view.draw_plan(*in_force)
        self.replay_text.content = (
            f"**replaying {rec.label}**: step {rec.first_step + k} ({k * self.dt:.2f} s in), "
            f"{len(rec.plans)} replans; choose {LIVE} to go back"
        )

    def _show_rerun_command(self) -> None:
        rec = self.replaying
        if rec is None or rec.path is None:
            self.client.add_notification("No file", "this rollout was not written to a file.", auto_close_seconds=4.0)
            return
        command = rerun_command(rec.path)
        self.replay_text.content = f"open it with:  \n`{command}`"
        self.client.add_notification("Open in rerun", command, auto_close_seconds=15.0)

    def end_replay(self) -> None:
        """Back to the live scene (Run, Reset, or the Rollout dropdown's (live))."""
        if self.replaying is None:
            return
        self.replaying = None
        self.replay_slider.disabled, self.rerun_button.disabled = True, True
        self.replay_text.content = ""
        if self.rollout_choice.value != LIVE:
            self.rollout_choice.value = LIVE
        self.view.end_replay()
        if self.last_plan is not None:
            self._show_plan(self.last_plan, self.view.anchor())
