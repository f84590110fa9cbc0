"""The door view: the Adroit hand and the door in MuJoCo physics, drawn from the model's meshes.

Presets set the paper's three door goals (keep closed, open, open to an angle, the angle from a
slider); the Describe-the-goal box and the Spec can set any other. Every change re-samples the
guided plans from the current state: every plan's palm path is drawn faded by rank, the chosen
one in white with ghost hands (the planned states through forward kinematics, as wire skeletons)
along it, and a plot shows every plan's planned hinge angle over the plan. Run executes the
chosen plan through the executor in MuJoCo; an episode is the env's 200 steps.
"""

from __future__ import annotations

import numpy as np
import trimesh
import viser

from dog_core.errors import DogError
from dog_core.goals import Goal, parse_goal
from dog_core.goals.terms import Partial
from dog_core.planning.guided import Plan, SamplerSettings
from dog_core.recording import energy_colors
from dog_core.worlds.door.env import HINGE, HINGE_MAX, LATCH, PALM, STATE_DIMS
from dog_core.worlds.door.episodes import DoorEpisodes
from dog_core.worlds.door.pose import DoorPoser, body_meshes
from dog_core.worlds.door.scenarios import DOOR_SCENARIOS, open_to
from playground.plan_fan import FAN_STYLE, best_plans, fan_colors, legend, plans_and_energy, segment_colors, set_visible
from playground.rollout_controls import SECONDS_X

PRESETS = ("unguided", "open", "keep-closed", "open to the angle")
"""The Goal panel's presets: the door's scenarios, the angle one taking the slider's angle."""
BACKGROUND_RGB = (40, 44, 52)
GHOST_RGB = (235, 235, 255)
GHOST_EVERY = 6
"""Plan steps between the chosen plan's ghost hands."""
LINE_SCALE = 0.25
"""The door scene is a few tens of centimetres across: its lines are this fraction of the fan's
widths (FAN_STYLE, sized for the maze's metres)."""
THIN, THICK, CHOSEN = (LINE_SCALE * w for w in (FAN_STYLE.thin, FAN_STYLE.thick, FAN_STYLE.chosen))
DENOISE_LIFT = 0.25
"""Metres above the guided palm paths at which the scrubber draws the unguided ones."""


def hand_bones(model) -> list[tuple[int, int]]:
    """(parent, child) body pairs of the hand below the wrist: a ghost hand's wire skeleton (the
    forearm, drawn from its origin at the slide's far end, would cross the scene)."""
    wrist = model.body("wrist").id
    below = {wrist}
    for b in range(wrist + 1, model.nbody):  # MuJoCo numbers a child after its parent
        if int(model.body_parentid[b]) in below:
            below.add(b)
    return [(int(model.body_parentid[b]), b) for b in sorted(below - {wrist})]


def preset_spec(name: str, angle: float) -> str:
    """The goal spec of a preset (`open to the angle`: the slider's angle)."""
    return open_to(angle) if name == "open to the angle" else DOOR_SCENARIOS[name].goal


def preset_of(spec: str) -> tuple[str, float | None]:
    """The preset (and angle) a spec is, or ("(custom)", None)."""
    for name in PRESETS[:-1]:
        if parse_goal(DOOR_SCENARIOS[name].goal, STATE_DIMS).to_spec() == parse_goal(spec, STATE_DIMS).to_spec():
            return name, None
    terms = parse_goal(spec, STATE_DIMS).terms
    if len(terms) == 1 and isinstance(terms[0], Partial) and set(terms[0].targets) == {"hinge"}:
        angle = float(terms[0].targets["hinge"])
        if parse_goal(open_to(angle), STATE_DIMS).to_spec() == terms[0].to_spec():
            return "open to the angle", angle
    return "(custom)", None


class DoorView:
    """What a door tab shows and edits."""

    label = "DOG Playground: Adroit door"
    preview = None
    plot_every = 5

    def __init__(self, session) -> None:
        self.session, self.client, self.world = session, session.client, session.world
        self.dims = session.dims
        u = self.world.make_env().unwrapped
        self.poser = DoorPoser(u)  # the bodies, on the rollout thread
        self.ghost_poser = DoorPoser(u)  # the plan's ghosts, on the planning worker
        self.meshes = body_meshes(u.model)
        self.bones = hand_bones(u.model)
        self.plan_dt = self.world.scene.dt * session.shared.planner.stride
        self.max_steps = self.world.agent_defaults().max_steps
        self._syncing = False
        self._custom_spec: str | None = None
        self._hinge: list[float] = []
        self._latch: list[float] = []
        self._fan: dict[str, object] = {}
        self._denoise: dict[str, object] = {}
        self._unguided = None
        self._trail = None
        self.scrubbing = False

    @staticmethod
    def draw_world(sc: viser.SceneApi, world) -> None:
        """A floor under the hand and the door (the bodies themselves move, `draw_static`)."""
        sc.set_up_direction("+z")
        floor = trimesh.creation.box(extents=(1.6, 1.6, 0.02))
        floor.apply_translation((0.0, 0.1, -0.3))
        floor.visual = trimesh.visual.ColorVisuals(floor, vertex_colors=np.tile([70, 76, 90, 255], (8, 1)))
        sc.add_mesh_trimesh("/world/floor", floor)

    @staticmethod
    def frame_camera(cam, world) -> None:
        """Behind and beside the hand, looking at the door."""
        cam.up, cam.position, cam.look_at = (0.0, 0.0, 1.0), (0.45, -0.7, 0.55), (-0.05, 0.1, 0.2)

    def sampler_defaults(self) -> SamplerSettings:
        return self.world.sampler_defaults()

    # -- GUI -----------------------------------------------------------------------------------
    def build_goal_controls(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Goal"):
            self.preset = gui.add_dropdown(
                "Preset", ["(custom)", *PRESETS], initial_value="open", hint="one of the door's goals"
            )
            self.angle = gui.add_slider(
                "Target angle",
                0.0,
                HINGE_MAX,
                0.05,
                0.8,
                hint="rad, for 'open to the angle' (0 closed, 1.57 wide open)",
            )
            self.spec_text = gui.add_text(
                "Spec",
                initial_value=self.goal_spec(),
                hint="the whole goal in the goal language (docs/goals.md), any of the door's 39 dims; Enter applies",
            )
        self.preset.on_update(lambda _: self._apply_preset())
        self.angle.on_update(lambda _: self._on_angle())
        self.spec_text.on_update(lambda _: self._apply_spec_text())

    def build_sampler_controls(self) -> None:
        pass

    def build_run_controls(self) -> None:
        self.door_plot = self.client.gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.zeros(1)),
            series=(
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="hinge (rad)", stroke="teal"),
                viser.uplot.Series(label="latch (rad)", stroke="orange"),
            ),
            title="door hinge and latch",
            aspect=2.0,
            scales=SECONDS_X,
        )
        self._plan_plot = None

    def check_goal_text(self, spec: str) -> None:
        """The world's own check: a hinge angle the door can reach."""
        self.world.check_goal(spec, ())

    def set_goal_spec(self, spec: str) -> None:
        """Run `spec` (checked) in place of the preset; choosing a preset goes back to them."""
        self.world.check_goal(spec, ())
        name, angle = preset_of(spec)
        self._syncing = True
        try:
            self._custom_spec = None if name != "(custom)" else spec
            if angle is not None:
                self.angle.value = angle
            self.preset.value = name
        finally:
            self._syncing = False
        self.session.refresh()

    def _apply_spec_text(self) -> None:
        """A typed spec: run it if the door can meet it, else say why and show the goal in force."""
        text = self.spec_text.value.strip()
        if self._syncing or text == self.goal_spec():
            return
        try:
            self.set_goal_spec(text)
        except DogError as e:
            self.client.add_notification("Goal not set", str(e), auto_close_seconds=8.0, color="red")
            self.draw_goal()

    def _apply_preset(self) -> None:
        if self._syncing or self.preset.value not in PRESETS:
            return
        self._custom_spec = None
        self.session.refresh()

    def _on_angle(self) -> None:
        if self._syncing:
            return
        self._custom_spec = None
        self._syncing = True
        try:
            self.preset.value = "open to the angle"
        finally:
            self._syncing = False
        self.session.refresh()

    # -- what the session asks -----------------------------------------------------------------
    def goal_spec(self) -> str:
        if not hasattr(self, "preset"):  # building the controls
            return preset_spec("open", 0.8)
        if self._custom_spec is not None or self.preset.value not in PRESETS:
            return self._custom_spec or ""
        return preset_spec(self.preset.value, float(self.angle.value))

    def goal(self) -> Goal:
        return parse_goal(self.goal_spec(), self.dims)

    def obstacles(self) -> list:
        return []

    def agent_overrides(self) -> dict:
        return {}

    def episodes(self, state: np.ndarray | None, obstacles: list) -> DoorEpisodes:
        return self.world.episodes(1, 0)  # the door of reset seed 0, closed, the hand at rest

    def anchor(self) -> None:
        return None

    def stop(self, terminated: bool) -> tuple[str, str] | None:
        if self.session.env_step >= self.max_steps:
            return f"the episode's {self.max_steps} steps are done", "blue"
        return None

    # -- drawing -------------------------------------------------------------------------------
    def draw_static(self) -> None:
        sc = self.client.scene
        self.body_handles = {}
        for b, (verts, faces, colors) in self.meshes.items():
            mesh = trimesh.Trimesh(verts, faces, process=False)
            rgba = colors.copy()
            rgba[:, 3] = 255
            mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=rgba)
            self.body_handles[b] = sc.add_mesh_trimesh(f"/door/{self.poser.body_name(b)}", mesh)
        self._draw_bodies()

    def _draw_bodies(self, state: np.ndarray | None = None) -> None:
        xpos, xquat = self.poser.body_poses(self.session.state if state is None else state)
        for b, h in self.body_handles.items():
            h.position, h.wxyz = tuple(xpos[b]), tuple(xquat[b])

    def _skeleton(self, states: np.ndarray) -> np.ndarray:
        """[K, D] states -> [K * bones, 2, 3] the hand's bones (parent to child body origins)."""
        segs = []
        for s in states:
            xpos, _ = self.ghost_poser.body_poses(s)
            segs += [(xpos[p], xpos[b]) for p, b in self.bones]
        return np.asarray(segs, np.float32).reshape(-1, 2, 3)

    def draw_goal(self) -> None:
        self._syncing = True
        try:
            self.spec_text.value = self.goal_spec()
        finally:
            self._syncing = False

    @staticmethod
    def _palm_segments(plans: np.ndarray, lift: float = 0.0) -> np.ndarray:
        palm = plans[..., PALM : PALM + 3].astype(np.float32).copy()
        palm[..., 2] += lift
        return np.stack([palm[:, :-1], palm[:, 1:]], axis=2)

    def draw_plan(self, plan: Plan, anchor) -> str:
        """Every plan's palm path faded by rank (the best few thicker), the chosen one in white with
        ghost hands along it, and every plan's planned hinge angle in the plot."""
        plans, energy = plans_and_energy(plan)
        chosen = int(plan.chosen[0])
        sc, fan = self.client.scene, self._fan
        seg = self._palm_segments(plans)
        per_plan = seg.shape[1]
        cols = segment_colors(fan_colors(energy, BACKGROUND_RGB), per_plan)
        fan["plans"] = sc.add_line_segments("/session/plans", seg.reshape(-1, 2, 3), cols, thickness=THIN)
        best = best_plans(energy)
        fan["best"] = sc.add_line_segments(
            "/session/plans_best",
            seg[best].reshape(-1, 2, 3),
            segment_colors(energy_colors(energy)[best], per_plan),
            thickness=THICK,
        )
        fan["chosen"] = sc.add_line_segments("/session/chosen", seg[chosen], (255, 255, 255), thickness=CHOSEN)
        ghosts = self._skeleton(plans[chosen, GHOST_EVERY::GHOST_EVERY])
        fan["ghosts"] = sc.add_line_segments("/session/ghosts", ghosts, GHOST_RGB, thickness=THIN * 1.5)
        if self.scrubbing:
            self._show_fan(False)
        self._plot_plans(plans, chosen)
        end = plans[:, -1, HINGE]
        return (
            f"plan: {plan.seconds * 1000:.0f} ms, {len(plans)} samples; planned hinge at the end "
            f"{end.min():.2f}-{end.max():.2f} rad (chosen {end[chosen]:.2f})"
        )

    def _plot_plans(self, plans: np.ndarray, chosen: int) -> None:
        """Every plan's hinge angle over the plan, the chosen one first."""
        t = np.arange(plans.shape[1]) * self.plan_dt
        order = [chosen, *(k for k in range(len(plans)) if k != chosen)]
        data = (t, *(plans[k, :, HINGE] for k in order))
        if self._plan_plot is None or len(self._plan_plot.data) != len(data):
            if self._plan_plot is not None:
                self._plan_plot.remove()
            series = [
                viser.uplot.Series(label="plan t (s)"),
                viser.uplot.Series(label="chosen", stroke="white", width=3),
            ]
            series += [viser.uplot.Series(label=f"plan {k}", stroke="rgba(120,160,255,0.5)") for k in order[1:]]
            self._plan_plot = self.client.gui.add_uplot(
                data=data, series=tuple(series), title="planned hinge angle (rad)", aspect=2.0, scales=SECONDS_X
            )
        else:
            self._plan_plot.data = data

    def draw_unguided(self, plan: Plan | None, anchor) -> None:
        """The unguided palm paths from the same noise, in grey (None: remove)."""
        if plan is None:
            if self._unguided is not None:
                self._fan.pop("unguided", None)
                self._unguided.remove()
                self._unguided = None
            return
        seg = self._palm_segments(plans_and_energy(plan)[0])
        self._unguided = self._fan["unguided"] = self.client.scene.add_line_segments(
            "/session/unguided", seg.reshape(-1, 2, 3), FAN_STYLE.unguided_rgb, thickness=THIN
        )
        if self.scrubbing:
            self._show_fan(False)

    def _show_fan(self, visible: bool) -> None:
        set_visible(self._fan.values(), visible)

    def draw_denoising(self, guided: np.ndarray | None, unguided: np.ndarray | None, energy, anchor=None) -> None:
        """One reverse step's x_t [N, H, D] as palm paths, the unguided ones DENOISE_LIFT above
        (the plan hidden meanwhile); None closes the scrubber."""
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
        seg = self._palm_segments(guided)
        cols = segment_colors(fan_colors(energy, BACKGROUND_RGB), seg.shape[1])
        d = self._denoise
        d["guided"] = sc.add_line_segments("/session/denoise/guided", seg.reshape(-1, 2, 3), cols, thickness=THIN * 1.5)
        grey = self._palm_segments(unguided, DENOISE_LIFT)
        d["unguided"] = sc.add_line_segments(
            "/session/denoise/unguided", grey.reshape(-1, 2, 3), FAN_STYLE.unguided_rgb, thickness=THIN * 1.5
        )
        palm = guided[0, 0, PALM : PALM + 3]
        for key, text, lift in (("guided", "guided", 0.08), ("unguided", "unguided, same noise", 0.08 + DENOISE_LIFT)):
            d[f"label_{key}"] = sc.add_label(
                f"/session/denoise/label_{key}", text, position=(float(palm[0]), float(palm[1]), float(palm[2]) + lift)
            )

    def legend(self, plan: Plan, unguided: bool) -> str:
        return legend(plans_and_energy(plan)[1], unguided, what="palm paths")

    def draw_state(self, terminated: bool) -> None:
        self._draw_bodies()

    def plot(self, t: np.ndarray) -> None:
        state = self.session.state
        self._hinge.append(float(state[HINGE]))
        self._latch.append(float(state[LATCH]))
        self.door_plot.data = (t, np.array(self._hinge), np.array(self._latch))

    def on_reset(self) -> None:
        self._hinge, self._latch = [], []
        self._draw_bodies()

    def draw_replay(self, state: np.ndarray, anchor, trail: np.ndarray, anchors: list) -> None:
        """A recorded moment: the bodies where they were and the palm's path up to then."""
        self._draw_bodies(state)
        if len(trail) >= 2:
            seg = self._palm_segments(trail[None])[0]
            self._trail = self.client.scene.add_line_segments(
                "/session/trail", seg, (90, 170, 255), thickness=THIN * 1.5
            )

    def end_replay(self) -> None:
        if self._trail is not None:
            self._trail.remove()
            self._trail = None
        self._draw_bodies()
