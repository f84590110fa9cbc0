"""Watch the denoising: a scrubber over the reverse steps of the last replan, guided and unguided
from the same noise side by side, the paper's idea (a goal steering every reverse step) made visible.

A session mixes this in and provides `client`, `shared`, `view`, `agent`, `closed`, `status`,
`last_plan` and `_show_plan`. While the scrubber is closed nothing is recorded and nothing is
drawn: `sample_plans` is called without a trace. While it is open, each replan is followed (when
no newer request waits) by two traced samples from the same seed, cold: the guided one (the plan
itself when the replan was cold, as every paused one is) and the unguided one (scale 0, the goal
still scoring it); each keeps x_t after every reverse step, noise first. Closing drops both.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from dog_core.planning.guided import SamplerSettings, sample_plans


@dataclass
class Denoising:
    """The two traces of one replan: [steps + 1] arrays of [N, H, D] (x_t, noise first), and the
    energies of the guided trace's plans under the goal (its colours)."""

    guided: list[np.ndarray]
    unguided: list[np.ndarray]
    energy: np.ndarray
    anchor: object

    @property
    def steps(self) -> int:
        return len(self.guided) - 1


class DenoisingPanel:
    denoising: Denoising | None = None

    def _build_denoising_panel(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Denoising", expand_by_default=False):
            self.watch = gui.add_checkbox(
                "Watch the denoising",
                False,
                hint="keep every reverse step of each replan, guided and unguided from the same noise (costs two samples)",
            )
            self.scrub = gui.add_slider(
                "Reverse step", 0, 1, 1, 0, disabled=True, hint="0: the noise; the last: the plans"
            )
            self.scrub_text = gui.add_markdown("")
        self.watch.on_update(lambda _: self._toggle_watch())
        self.scrub.on_update(lambda _: self._draw_scrub())

    @property
    def watching(self) -> bool:
        return bool(getattr(self, "watch", None) is not None and self.watch.value)

    def _toggle_watch(self) -> None:
        if self.watching:
            self.refresh()  # the next replan records its denoising
            return
        self.denoising = None  # nothing kept while closed
        self.scrub.disabled = True
        self.scrub_text.content = ""
        self.view.draw_denoising(None, None, None, None)
        if self.last_plan is not None:
            self._show_plan(self.last_plan, self.view.anchor())

    def _record_denoising(self, state: np.ndarray, settings: SamplerSettings, seed: int, history, anchor) -> None:
        """The traces of this replan's guided and unguided samples (same seed, cold), then step K drawn."""
        self.status.say(planner="recording the denoising (two traced samples)...")
        goal = self.agent.goal
        hist = torch.from_numpy(np.nan_to_num(history)) if history is not None else None
        guided: list[np.ndarray] = []
        unguided: list[np.ndarray] = []
        with self.shared.plan_lock:
            plan = sample_plans(self.shared.planner, goal, state[None], settings, seed=seed, history=hist, trace=guided)
            sample_plans(
                self.shared.planner,
                goal,
                state[None],
                replace(settings, scale=0.0),
                seed=seed,
                history=hist,
                trace=unguided,
            )
        if self.closed or not self.watching:
            return
        self.denoising = Denoising([g[0] for g in guided], [u[0] for u in unguided], plan.energy[0], anchor)
        k = self.denoising.steps
        self.scrub.max, self.scrub.disabled = k, False
        if self.scrub.value != k:
            self.scrub.value = k  # (draws it)
        else:
            self._draw_scrub()
        if self.last_plan is not None:
            self._show_plan(self.last_plan, anchor, redraw=False)

    def _draw_scrub(self) -> None:
        d = self.denoising
        if d is None:
            return
        k = min(max(int(self.scrub.value), 0), d.steps)
        self.view.draw_denoising(d.guided[k], d.unguided[k], d.energy, d.anchor)
        what = "the noise" if k == 0 else ("the plans" if k == d.steps else f"x_t after {k} reverse steps")
        self.scrub_text.content = (
            f"**step {k} of {d.steps}**: {what}  \nguided (the goal steering each step) | unguided (the same noise)"
        )
