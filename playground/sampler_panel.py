"""The Sampler panel of a session, for every world: the sampler's settings and the closed loop's
controls, each with its tooltip, and what they make (`SamplerSettings`, `AgentConfig`).

A session mixes this in and provides `client`, `world`, `view`, `shared`, `agent` and `refresh()`.
"""

from __future__ import annotations

from dataclasses import replace

from dog_core.planning.agent import AgentConfig
from dog_core.planning.guided import SamplerSettings

CARRIED = ("samples", "steps", "scale", "gradient", "grad_norm", "method", "warm")
"""The controls a scene switch keeps when the user moved them: the sampler's own. The replan
interval (in env steps, each world's own rate) and the actor (a PD controller where the world
has one) belong to the world and start at its defaults."""


class SamplerPanel:
    def changed_settings(self) -> dict[str, object]:
        """The carried controls the user moved away from this world's defaults, by name."""
        return {n: getattr(self, n).value for n in CARRIED if getattr(self, n).value != self._initial[n]}

    def apply_settings(self, values: dict[str, object]) -> list[str]:
        """Set the controls in `values` where this panel can hold the value; returns their labels."""
        applied = []
        for name, value in values.items():
            handle = getattr(self, name, None)
            if handle is None or (hasattr(handle, "options") and value not in handle.options):
                continue
            if hasattr(handle, "max") and not handle.min <= value <= handle.max:
                continue
            handle.value = value
            applied.append(handle.label)
        return applied

    def _build_sampler_panel(self) -> None:
        gui, view = self.client.gui, self.view
        d = self.sampler_defaults = view.sampler_defaults()
        agent = self.world.agent_defaults()
        actors = ["executor"] + (["PD controller"] if self.world.pd_controller() is not None else [])
        with gui.add_folder("Sampler"):
            self.samples = gui.add_slider(
                "Samples", 2, 256, 2, d.samples, hint="plans drawn per replan: the width of the fan"
            )
            self.steps = gui.add_slider(
                "Diffusion steps", 1, 100, 1, d.steps or 100, hint="reverse (denoising) steps per replan"
            )
            self.scale = gui.add_slider(
                "Guidance scale",
                0.0,
                1.0,
                0.01,
                d.scale,
                hint="how hard the goal's gradient steers sampling (0: unguided)",
            )
            self.gradient = gui.add_dropdown(
                "Gradient",
                ["on x0_hat", "through model"],
                initial_value="through model" if d.through_model else "on x0_hat",
                hint="through model: the paper's gradient (slower); on x0_hat: the cheap one",
            )
            self.warm = gui.add_checkbox(
                "Warm-start replans", agent.warm_start, hint="while running: refine the last plans"
            )
            self.grad_norm = gui.add_dropdown(
                "Gradient norm",
                ["unit", "raw", "clip"],
                initial_value=d.grad_norm,
                hint="unit: each plan's gradient scaled to unit RMS; raw: as is; clip: per-waypoint norm capped",
            )
            self.replan = gui.add_slider(
                "Replan every (steps)", 1, 100, 1, agent.replan_every, hint="env steps between replans while running"
            )
            self.method = gui.add_dropdown(
                "Method",
                ["guided", "sample-and-rank"],
                initial_value="guided",
                hint="guided: steer every reverse step; sample-and-rank: sample unguided, follow the lowest energy",
            )
            self.actor = gui.add_dropdown(
                "Actor", actors, initial_value="executor", hint="what turns the next waypoint into an action"
            )
            view.build_sampler_controls()
        self._initial = {n: getattr(self, n).value for n in CARRIED}
        for h in (self.samples, self.steps, self.scale, self.grad_norm, self.gradient, self.method):
            h.on_update(lambda _: self.refresh())
        for h in (self.replan, self.warm):
            h.on_update(lambda _: self.configure_agent())
        self.actor.on_update(lambda _: self._set_actor())

    def settings(self) -> SamplerSettings:
        """The Sampler panel's settings (over the view's defaults for what the panel does not show)."""
        scale = 0.0 if self.method.value == "sample-and-rank" else float(self.scale.value)
        return replace(
            self.sampler_defaults,
            samples=int(self.samples.value),
            steps=int(self.steps.value),
            scale=scale,
            grad_norm=self.grad_norm.value,
            through_model=self.gradient.value == "through model",
        )

    def agent_config(self) -> AgentConfig:
        """The world's agent settings with the panel's replan interval and warm start, and the view's own."""
        return replace(
            self.world.agent_defaults(),
            replan_every=int(self.replan.value),
            warm_start=bool(self.warm.value),
            **self.view.agent_overrides(),
        )

    def configure_agent(self) -> None:
        """A control of the closed loop changed: the agent takes it from its next step on."""
        if getattr(self, "agent", None) is not None:  # not while the page is being built
            self.agent.config = self.agent_config()

    def _actor(self):
        return self.world.pd_controller() if self.actor.value == "PD controller" else self.shared.executor

    def _set_actor(self) -> None:
        self.agent.executor = self._actor()
