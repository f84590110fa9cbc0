"""The status line under Run / Pause: what the planner and the robot are doing, always both.

Before it, each event overwrote one markdown text, so the page said "planning..." or the last
plan's time but never both what the planner was doing and whether the robot ran. Now the planner
part (planning, a preview, the plan drawn, the unguided overlay, an error) and the robot part
(paused, running with its real-time factor, why it stopped) are kept apart and shown together.
"""

from __future__ import annotations

import threading


class StatusLine:
    """Two parts, each set on its own; every change redraws the line (one markdown message)."""

    def __init__(self, handle) -> None:
        self.handle = handle
        self.planner = "starting"
        self.robot = "paused at step 0"
        self.note = ""
        self._lock = threading.Lock()
        self._render()

    @property
    def content(self) -> str:
        """The line as the page shows it."""
        return self.handle.content

    def say(self, planner: str | None = None, robot: str | None = None, note: str | None = None) -> None:
        """Set the planner's part, the robot's, or a one-off note (cleared by the next planner change)."""
        with self._lock:
            if planner is not None:
                self.planner, self.note = planner, ""
            if robot is not None:
                self.robot = robot
            if note is not None:
                self.note = note
            self._render()

    def _render(self) -> None:
        line = f"**planner** {self.planner}  \n**robot** {self.robot}"
        self.handle.content = line + (f"  \n{self.note}" if self.note else "")
