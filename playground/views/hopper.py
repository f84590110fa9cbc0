"""The hopper view, for every planar body (the hopper, HalfCheetah, Walker2d): the robot in MuJoCo
physics, its plan as ghost poses.

Sliders set the weights of the goal terms, forward speed (+ faster, - slower), torso height
(+ higher, - lower) and the world's stay-up guard (the hopper's keeps the planned torso up, the
cheetah's its pitch level); presets set them for the world's scenarios.
Every change re-samples the guided plan distribution from the current state: the chosen plan is
drawn as a row of ghost poses (planned states through forward kinematics) and every plan's torso
path as a thin line coloured by energy. A fall ends a rollout.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import mujoco
import numpy as np
import trimesh
import viser

from dog_core.errors import DogError
from dog_core.goals import Goal, parse_goal
from dog_core.goals.terms import Bound, Extremize
from dog_core.planning.guided import Plan, SamplerSettings
from dog_core.recording import energy_colors
from dog_core.worlds.locomotion.env import STATE_DIMS
from dog_core.worlds.locomotion.pose import HopperPoser, integrate_x
from dog_core.worlds.locomotion.scenarios import HOPPER_SCENARIOS, STAY_UP
from playground.plan_fan import (
    FAN_STYLE,
    best_plans,
    fan_colors,
    legend,
    plans_and_energy,
    segment_colors,
    set_visible,
)
from playground.rollout_controls import SECONDS_X
from playground.views.meshes import FLOOR_RGB


class HopperWeights(NamedTuple):
    """The goal sliders: speed (+ faster, - slower), height (+ higher, - lower), and the weight of
    the world's stay-up guard (the hopper's keeps the planned torso above 1.225 m)."""

    speed: float = 0.0
    height: float = 0.0
    stay_up: float = 0.0


def _guard_terms(guard: str, dims: tuple[str, ...]) -> list[Bound]:
    return [t for t in parse_goal(guard, dims).terms if isinstance(t, Bound)]


def _same_bound(a: Bound, b: Bound) -> bool:
    return a.dim == b.dim and a.sign == b.sign and a.level == b.level


def slider_weights(goal: str, dims: tuple[str, ...] = STATE_DIMS, guard: str = STAY_UP) -> HopperWeights:
    """The sliders for a goal made of maximize / minimize terms on vx and z and the stay-up guard's
    terms: `maximize:vx` is (1, 0, 0), `minimize:z,w=0.5 ; above:z=1.225,w=100` is (0, -0.5, 100)."""
    w = {"vx": 0.0, "z": 0.0, "stay_up": 0.0}
    guards = _guard_terms(guard, dims)
    for term in parse_goal(goal, dims).terms:
        if isinstance(term, Bound) and any(_same_bound(term, g) for g in guards):
            w["stay_up"] = max(w["stay_up"], term.weight)
        elif isinstance(term, Extremize) and term.dim in ("vx", "z"):
            w[term.dim] += -term.sign * term.weight
        else:
            raise DogError(
                f"the sliders hold maximize/minimize of vx and z and the stay-up guard ({guard}) only, "
                f"not {term.to_spec()!r}"
            )
    return HopperWeights(w["vx"], w["z"], w["stay_up"])


def presets_for(world) -> dict[str, HopperWeights]:
    """The sliders of each of the world's scenarios the sliders can show (`evaluate --scene S`'s)."""
    out = {}
    for name, sc in world.scenarios().items():
        try:
            out[name] = slider_weights(sc.goal, world.scene.state_dims, world.stay_up)
        except DogError:
            continue
    return out


HOPPER_PRESETS: dict[str, HopperWeights] = {n: slider_weights(s.goal) for n, s in HOPPER_SCENARIOS.items()}
"""The sliders of each hopper preset: the scenarios of `evaluate --scene hopper`."""
PAGE_STEPS = 2
"""DDIM steps per replan in the page, on a body's fast planner (`hopper-fast`, `walker2d-fast`): at the
world's 5 a hopper replan took ~50 ms in the page, every 2 env steps (16 ms of sim time), so the
robot ran at 0.2x real time; headless, 2 steps move every goal as 5 do (docs/playground.md, "The
hopper's fast planner" and "Every robot's page")."""
PAGE_GUIDE_FRACTION = 0.5
"""Of the page's 2 reverse steps, only the last is guided: one backward pass fewer per replan, the
goals moved as guiding both (headless), the page faster (docs/playground.md, "One tab plans on
its own thread")."""
BODY_RGB = (204, 153, 102)
DENOISE_LIFT = 1.2
"""Metres above the guided torso paths at which the scrubber draws the unguided ones."""
GHOST_RGB = (235, 235, 255)


def hopper_goal_spec(weights: HopperWeights, dims: tuple[str, ...] = STATE_DIMS, guard: str = STAY_UP) -> str:
    """The goal text for the sliders: `maximize:vx ; above:z=1.225,w=100` and so on."""
    terms = []
    for dim, w in (("vx", weights.speed), ("z", weights.height)):
        if abs(w) > 1e-9:
            how = "maximize" if w > 0 else "minimize"
            terms.append(f"{how}:{dim}" + ("" if abs(abs(w) - 1.0) < 1e-9 else f",w={abs(w):g}"))
    if weights.stay_up > 1e-9:
        terms.extend(replace(g, weight=weights.stay_up).to_spec() for g in _guard_terms(guard, dims))
    return " ; ".join(terms)


class HopperView:
    """What a hopper (or other planar body's) tab shows and edits."""

    label = "DOG Playground: hopper, cheetah, walker"
    preview = None
    plot_every = 10

    def __init__(self, session) -> None:
        self.session, self.client, self.world = session, session.client, session.world
        self.dims = session.dims
        self.vx, self.z = self.world.scene.dim_index("vx"), self.world.scene.dim_index("z")
        self.guard = self.world.stay_up
        self.presets = presets_for(self.world)
        model = self.world.make_env().unwrapped.model
        self.poser = HopperPoser(model, self.vx, self.vx)  # the body, on the rollout thread
        self.ghost_poser = HopperPoser(model, self.vx, self.vx)  # the plan's ghosts, on the worker: its own MjData
        self.plan_dt = self.world.scene.dt * session.shared.planner.stride
        self._syncing = False
        self._vx: list[float] = []
        self._z: list[float] = []
        self._unguided = None
        self._fan: dict[str, object] = {}
        """The plan's nodes by name, hidden while the denoising scrubber draws in their place."""
        self._denoise: dict[str, object] = {}
        self.scrubbing = False

    @staticmethod
    def draw_world(sc: viser.SceneApi, world) -> None:
        """The floor with a stripe every metre, into a tab's scene."""
        sc.set_up_direction("+z")
        floor = trimesh.creation.box(extents=(80.0, 2.0, 0.02))
        floor.apply_translation((38.0, 0.0, -0.01))
        floor.visual = trimesh.visual.ColorVisuals(floor, vertex_colors=np.tile([*FLOOR_RGB, 255], (8, 1)))
        sc.add_mesh_trimesh("/world/floor", floor)
        stripes = np.array([[[k, -1.0, 0.001], [k, 1.0, 0.001]] for k in range(-2, 79)], np.float32)
        sc.add_line_segments("/world/metres", stripes, (120, 140, 160), thickness=0.01)

    @staticmethod
    def frame_camera(cam, world) -> None:
        """A camera beside the start (the server's initial one, or a tab's after a switch)."""
        # up, position, then look_at: a tab's camera moves its look_at along with a new position
        cam.up, cam.position, cam.look_at = (0.0, 0.0, 1.0), (0.5, -4.0, 1.4), (0.0, 0.0, 0.8)

    def sampler_defaults(self) -> SamplerSettings:
        """PAGE_STEPS and PAGE_GUIDE_FRACTION on a world with a fast planner measured at them (the
        hopper's, the walker's), else the world's."""
        if self.world.scene.fast_checkpoint is None:
            return self.world.sampler_defaults()
        return replace(self.world.sampler_defaults(), steps=PAGE_STEPS, guide_fraction=PAGE_GUIDE_FRACTION)

    # -- GUI -----------------------------------------------------------------------------------
    def build_goal_controls(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Goal"):
            self.preset = gui.add_dropdown(
                "Preset",
                ["(custom)", *self.presets],
                initial_value="faster" if "faster" in self.presets else "(custom)",
                hint=f"the sliders of one of the {self.world.scene.name}'s scenarios",
            )
            self.speed_w = gui.add_slider("Speed weight", -1.0, 1.0, 0.05, 1.0, hint="+ faster, - slower")
            self.height_w = gui.add_slider("Height weight", -1.0, 1.0, 0.05, 0.0, hint="+ higher, - lower")
            self.stay_up_w = gui.add_slider(
                "Stay-up weight",
                *Bound.weight_bounds,
                10.0,
                self.presets["faster"].stay_up if "faster" in self.presets else 0.0,
                hint=f"the weight of the stay-up guard `{self.guard}`",
            )
            self.spec_text = gui.add_markdown("")
        self.preset.on_update(lambda _: self._apply_preset())
        for h in (self.speed_w, self.height_w, self.stay_up_w):
            h.on_update(lambda _: self._on_weights())

    def build_sampler_controls(self) -> None:
        held = self.world.agent_defaults().held_dims
        self.hold_vx = self.client.gui.add_checkbox(
            "Executor holds vx",
            self.world.scene.dim_index("vx") in held,
            hint="hand the executor the body's own forward speed, not the plan's",
        )
        self.hold_vx.on_update(lambda _: self.session.configure_agent())

    def build_run_controls(self) -> None:
        self.vx_z_plot = self.client.gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.zeros(1)),
            series=(
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="vx (m/s)", stroke="teal"),
                viser.uplot.Series(label="z (m)", stroke="orange"),
            ),
            title="forward speed and torso height",
            aspect=2.0,
            scales=SECONDS_X,
        )

    _custom_spec: str | None = None
    """A goal the sliders cannot show (the "Describe the goal" box's answer), until a slider moves."""

    def check_goal_text(self, spec: str) -> None:
        """The world's own check (no obstacles here; no terms that can never hold together)."""
        self.world.check_goal(spec, ())

    def set_goal_spec(self, spec: str) -> None:
        """Run `spec` (a checked spec) in place of the sliders' goal; moving a slider or choosing a
        preset goes back to the sliders."""
        parse_goal(spec, self.dims)
        self._syncing = True
        try:
            self._custom_spec = spec
            self.preset.value = "(custom)"
        finally:
            self._syncing = False
        self.session.refresh()

    def _apply_preset(self) -> None:
        name = self.preset.value
        if name not in self.presets:
            return
        self._custom_spec = None
        self._syncing = True
        try:  # a preset sets its goal's weights, nothing else: every goal runs with the same sampler
            self.speed_w.value, self.height_w.value, self.stay_up_w.value = self.presets[name]
        finally:
            self._syncing = False
        self.session.refresh()

    def _on_weights(self) -> None:
        if self._syncing:
            return
        self._custom_spec = None
        match = [k for k, v in self.presets.items() if np.allclose(v, self.weights())]
        self.preset.value = match[0] if match else "(custom)"
        self.session.refresh()

    def weights(self) -> HopperWeights:
        return HopperWeights(float(self.speed_w.value), float(self.height_w.value), float(self.stay_up_w.value))

    # -- what the session asks -----------------------------------------------------------------
    def goal_spec(self) -> str:
        if self._custom_spec is not None:
            return self._custom_spec
        return hopper_goal_spec(self.weights(), self.dims, self.guard)

    def goal(self) -> Goal:
        return parse_goal(self.goal_spec(), self.dims)

    def obstacles(self) -> list:
        return []

    def agent_overrides(self) -> dict:
        return {"held_dims": (self.vx,) if self.hold_vx.value else ()}

    def episodes(self, state: np.ndarray | None, obstacles: list):
        return self.world.episodes(1, 0)  # standing, from reset seed 0 (no obstacles on this floor)

    @property
    def x(self) -> float:
        """The torso's forward position now (the observation has no x)."""
        return float(self.session.batch.x()[0])

    def anchor(self) -> float:
        return self.x

    def stop(self, terminated: bool) -> tuple[str, str] | None:
        return ("fell", "red") if terminated else None

    # -- drawing -------------------------------------------------------------------------------
    def draw_static(self) -> None:
        sc = self.client.scene
        body = []
        for r, half in zip(self.poser.radii, self.poser.half_lengths):
            mesh = trimesh.creation.capsule(height=2 * float(half), radius=float(r), count=[12, 12])
            mesh.visual = trimesh.visual.ColorVisuals(
                mesh, vertex_colors=np.tile([*BODY_RGB, 255], (len(mesh.vertices), 1))
            )
            body.append(mesh)
        name = self.world.scene.name
        self.body_handles = [sc.add_mesh_trimesh(f"/{name}/{n}", m) for n, m in zip(self.poser.names, body)]
        self._draw_body()

    def _draw_body(self, x: float | None = None, state: np.ndarray | None = None) -> None:
        """The body at (x, state): the live one by default, a recorded one in a replay."""
        d = self.poser.data
        x = self.x if x is None else x
        self.poser.segments(x, self.session.state if state is None else state)  # runs the kinematics into poser.data
        quat = np.zeros(4)
        for h, g in zip(self.body_handles, self.poser.geoms):
            mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
            h.position, h.wxyz = tuple(d.geom_xpos[g]), tuple(quat)
        cam = self.client.camera
        try:
            cam.position = (x + 0.5, -4.0, 1.4)  # then look_at: setting position shifts look_at with it
            cam.look_at = (x, 0.0, 0.8)
        except Exception:  # noqa: BLE001 - a camera not yet known to the client
            pass

    def draw_goal(self) -> None:
        self.spec_text.content = f"goal: `{self.goal_spec() or '(none)'}`"

    def draw_plan(self, plan: Plan, x0: float) -> str:
        """The chosen plan as ghost poses and its torso path thickest in white; every plan's torso
        path faded by rank, the best few again thicker (playground/plan_fan.py)."""
        plans, energy = plans_and_energy(plan)
        ghosts = self.ghost_poser.plan_segments(x0, plans[plan.chosen[0]], self.plan_dt, every=4)
        sc = self.client.scene
        fan = self._fan
        fan["ghosts"] = sc.add_line_segments("/session/ghosts", ghosts.reshape(-1, 2, 3), GHOST_RGB, thickness=0.02)
        seg = self._torso_segments(plans, x0)
        per_plan = seg.shape[1]
        cols = segment_colors(fan_colors(energy, FLOOR_RGB), per_plan)
        fan["plans"] = sc.add_line_segments("/session/plans", seg.reshape(-1, 2, 3), cols, thickness=FAN_STYLE.thin)
        best = best_plans(energy)
        fan["best"] = sc.add_line_segments(
            "/session/plans_best",
            seg[best].reshape(-1, 2, 3),
            segment_colors(energy_colors(energy)[best], per_plan),
            thickness=FAN_STYLE.thick,
        )
        fan["chosen"] = sc.add_line_segments(
            "/session/chosen", seg[plan.chosen[0]], (255, 255, 255), thickness=FAN_STYLE.chosen / 2
        )
        if self.scrubbing:
            self._show_fan(False)
        mean_vx, mean_z = float(plans[..., self.vx].mean()), float(plans[..., self.z].mean())
        return (
            f"plan: {plan.seconds * 1000:.0f} ms, {len(plans)} samples; planned vx {mean_vx:.2f} m/s, z {mean_z:.2f} m"
        )

    def _torso_segments(self, plans: np.ndarray, x0: float, y: float = 0.3) -> np.ndarray:
        """[N, H, D] plans -> [N, H - 1, 2, 3] torso paths (x integrated from the planned vx)."""
        x = integrate_x(np.full(len(plans), x0), plans[..., self.vx], self.plan_dt)
        torso = np.stack([x, np.full_like(x, y), plans[..., self.z]], axis=-1).astype(np.float32)
        return np.stack([torso[:, :-1], torso[:, 1:]], axis=2)

    def draw_unguided(self, plan: Plan | None, x0: float | None) -> None:
        """The unguided torso paths from the same noise, in grey behind the guided ones (None: remove)."""
        if plan is None:
            if self._unguided is not None:
                self._fan.pop("unguided", None)
                self._unguided.remove()
                self._unguided = None
            return
        seg = self._torso_segments(plans_and_energy(plan)[0], x0, y=0.35)
        self._unguided = self._fan["unguided"] = self.client.scene.add_line_segments(
            "/session/unguided", seg.reshape(-1, 2, 3), FAN_STYLE.unguided_rgb, thickness=FAN_STYLE.thin
        )
        if self.scrubbing:
            self._show_fan(False)

    def _show_fan(self, visible: bool) -> None:
        set_visible(self._fan.values(), visible)

    def draw_denoising(self, guided: np.ndarray | None, unguided: np.ndarray | None, energy, x0=None) -> None:
        """One reverse step's x_t [N, H, D] as torso paths: the guided ones in the colour of their
        final energy where the plans go (the plan hidden meanwhile), the unguided ones from the same
        noise in grey, DENOISE_LIFT above them; None closes the scrubber."""
        sc = self.client.scene
        if guided is None:
            if self.scrubbing:
                self.scrubbing = False
                for h in self._denoise.values():
                    h.remove()
                self._denoise = {}
                self._show_fan(True)
            return
        if not self.scrubbing:
            self.scrubbing = True
            self._show_fan(False)
        seg = self._torso_segments(guided, x0)
        cols = segment_colors(fan_colors(energy, FLOOR_RGB), seg.shape[1])
        d = self._denoise
        d["guided"] = sc.add_line_segments(
            "/session/denoise/guided", seg.reshape(-1, 2, 3), cols, thickness=FAN_STYLE.thin * 1.5
        )
        grey = self._torso_segments(unguided, x0)
        grey[..., 2] += DENOISE_LIFT
        d["unguided"] = sc.add_line_segments(
            "/session/denoise/unguided", grey.reshape(-1, 2, 3), FAN_STYLE.unguided_rgb, thickness=FAN_STYLE.thin * 1.5
        )
        for key, text, z in (("guided", "guided", 0.4), ("unguided", "unguided, same noise", 0.4 + DENOISE_LIFT)):
            d[f"label_{key}"] = sc.add_label(f"/session/denoise/label_{key}", text, position=(x0 - 0.3, 0.3, z))

    def legend(self, plan: Plan, unguided: bool) -> str:
        return legend(plans_and_energy(plan)[1], unguided, what="torso paths")

    def draw_state(self, terminated: bool) -> None:
        self._draw_body()  # as often as the session's frame rate

    def plot(self, t: np.ndarray) -> None:
        state = self.session.state
        self._vx.append(float(state[self.vx]))
        self._z.append(float(state[self.z]))
        self.vx_z_plot.data = (t, np.array(self._vx), np.array(self._z))

    def on_reset(self) -> None:
        self._vx, self._z = [], []
        self._draw_body()

    def draw_replay(self, state: np.ndarray, x: float, trail: np.ndarray, xs: list) -> None:
        """A recorded moment: the body where it was and its torso's path up to then."""
        self._draw_body(float(x), state)
        if len(trail) >= 2:
            torso = np.stack([np.asarray(xs, np.float32), np.zeros(len(xs), np.float32), trail[:, self.z]], axis=-1)
            pts = np.stack([torso[:-1], torso[1:]], axis=1).astype(np.float32)
            self._trail = self.client.scene.add_line_segments("/session/trail", pts, (90, 170, 255), thickness=0.02)

    def end_replay(self) -> None:
        """Back to the live body."""
        if getattr(self, "_trail", None) is not None:
            self._trail.remove()
            self._trail = None
        self._draw_body()
