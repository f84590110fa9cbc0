"""One browser tab of the hopper scene: the robot in MuJoCo physics, its plan as ghost poses.

Sliders set the weights of the goal terms, forward speed (+ faster, - slower), torso height
(+ higher, - lower) and a stay-up guard (keep the planned torso up); presets set them for the
paper's four goals. Every change re-samples the guided plan distribution from the current state:
the chosen plan is drawn as a row of ghost poses (planned states through forward kinematics) and
every plan's torso path as a thin line coloured by energy. Run steps the physics in real time,
replanning every few steps; a fall ends the run.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
import torch
import trimesh
import viser

from dog_core.envs.episodes import HopperEpisodes
from dog_core.envs.hopper_pose import HopperPoser
from dog_core.errors import DogError
from dog_core.evaluation.hopper import HOPPER_SCENARIOS, STAY_UP_Z
from dog_core.goals import parse_goal
from dog_core.goals.terms import Bound, Extremize
from dog_core.planning.agent import due_plan_step
from dog_core.planning.guided import Plan, SamplerSettings, sample_plans
from dog_core.planning.waypoints import held_waypoints
from dog_core.recording import RerunRecorder, energy_colors
from dog_core.scenes import HOPPER
from playground.latest_wins import LatestWins
from playground.rollout_controls import SECONDS_X, RolloutControls
from playground.session_recording import SessionRecording


class HopperWeights(NamedTuple):
    """The goal sliders: speed (+ faster, - slower), height (+ higher, - lower), and the weight of
    the stay-up guard that keeps the planned torso above `STAY_UP_Z`."""

    speed: float = 0.0
    height: float = 0.0
    stay_up: float = 0.0


def slider_weights(goal: str) -> HopperWeights:
    """The sliders for a goal made of maximize / minimize terms on vx and z and the stay-up guard:
    `maximize:vx` is (1, 0, 0), `minimize:z,w=0.5 ; above:z=1.225,w=100` is (0, -0.5, 100)."""
    w = {"vx": 0.0, "z": 0.0, "stay_up": 0.0}
    for term in parse_goal(goal, HOPPER.state_dims).terms:
        if isinstance(term, Bound) and term.dim == "z" and term.sign > 0 and term.level == STAY_UP_Z:
            w["stay_up"] += term.weight
        elif isinstance(term, Extremize) and term.dim in ("vx", "z"):
            w[term.dim] += -term.sign * term.weight
        else:
            raise DogError(
                "the hopper's sliders hold maximize/minimize of vx and z and "
                f"above:z={STAY_UP_Z:g} only, not {term.to_spec()!r}"
            )
    return HopperWeights(w["vx"], w["z"], w["stay_up"])


HOPPER_PRESETS: dict[str, HopperWeights] = {n: slider_weights(s.goal) for n, s in HOPPER_SCENARIOS.items()}
"""The sliders of each preset: the scenarios of `evaluate --scene hopper`."""
BODY_RGB = (204, 153, 102)
GHOST_RGB = (235, 235, 255)


def hopper_goal_spec(weights: HopperWeights) -> str:
    """The goal text for the sliders: `maximize:vx ; above:z=1.225,w=100` and so on."""
    terms = []
    for dim, w in (("vx", weights.speed), ("z", weights.height)):
        if abs(w) > 1e-9:
            how = "maximize" if w > 0 else "minimize"
            terms.append(f"{how}:{dim}" + ("" if abs(abs(w) - 1.0) < 1e-9 else f",w={abs(w):g}"))
    if weights.stay_up > 1e-9:
        terms.append(Bound(dim="z", level=STAY_UP_Z, dims=HOPPER.state_dims, weight=weights.stay_up).to_spec())
    return " ; ".join(terms)


@dataclass
class HopperShared:
    """What every hopper tab uses: the model (loaded once) and recording."""

    planner: object
    executor: object
    plan_lock: threading.Lock
    make_recorder: Callable[[Path, str], RerunRecorder]
    rollouts_dir: Path
    recordings_dir: Path
    recorder: RerunRecorder | None = None


class HopperSession(RolloutControls):
    """Everything one client sees and does in the hopper scene."""

    def __init__(self, client: viser.ClientHandle, shared: HopperShared) -> None:
        self.client, self.shared = client, shared
        self.dims = shared.planner.state_dims
        self.env = gym.make("Hopper-v5")
        self.dt = float(self.env.unwrapped.dt)
        self.poser = HopperPoser(self.env.unwrapped.model)
        self.lock = threading.RLock()
        self.closed = False
        self.last_plan: Plan | None = None
        self._followed: tuple[np.ndarray, int] | None = None
        self._requested_at = -(10**9)
        self._series: dict[str, list[float]] = {"t": [], "vx": [], "z": []}
        self.worker = LatestWins(f"hopper-plan-{client.client_id}", on_error=self.show_error)
        self.recording = SessionRecording(
            client.client_id,
            shared.make_recorder,
            shared.recorder,
            shared.rollouts_dir,
            shared.recordings_dir,
            on_error=lambda msg: client.add_notification("Recording stopped", msg, color="yellow"),
        )
        self._new_world()
        self._build_gui()
        self._build_body()
        self._draw_body()
        self.refresh()

    # -- state ---------------------------------------------------------------------------------
    def _new_world(self) -> None:
        self.world = HopperEpisodes(self.env, [0])
        self.x = float(self.world.x()[0])
        self.state = self.world.observe()[0]
        self.env_step, self.sim_time, self._followed = 0, 0.0, None

    # -- GUI -----------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Goal"):
            self.preset = gui.add_dropdown("Preset", ["(custom)", *HOPPER_PRESETS], initial_value="faster")
            self.speed_w = gui.add_slider("Speed weight", -1.0, 1.0, 0.05, 1.0, hint="+ faster, - slower")
            self.height_w = gui.add_slider("Height weight", -1.0, 1.0, 0.05, 0.0, hint="+ higher, - lower")
            self.stay_up_w = gui.add_slider(
                "Stay-up weight",
                *Bound.weight_bounds,
                10.0,
                HOPPER_PRESETS["faster"].stay_up,
                hint=f"keeps the planned torso above {STAY_UP_Z:g} m",
            )
            self.spec_text = gui.add_markdown("")
        with gui.add_folder("Sampler"):
            self.samples = gui.add_slider("Samples", 2, 64, 2, 16)
            self.steps = gui.add_slider("Diffusion steps", 1, 50, 1, 10)
            self.scale = gui.add_slider("Guidance scale", 0.0, 0.5, 0.01, HOPPER_SCENARIOS["faster"].scale)
            faster = HOPPER_SCENARIOS["faster"]
            self.replan = gui.add_slider("Replan every (steps)", 1, 32, 1, faster.replan_every)
            self.hold_vx = gui.add_checkbox(
                "Executor holds vx",
                "vx" in faster.held_dims,
                hint="hand the executor the hopper's own forward speed, not the plan's (faster's preset)",
            )
        with gui.add_folder("Run") as self.run_folder:
            run, pause, reset = (gui.add_button(n) for n in ("Run", "Pause", "Reset"))
            self.record = gui.add_checkbox("Record session", False, hint="record to a new .rrd; download it on stop")
            self.status = gui.add_markdown("ready")
            self.plot = gui.add_uplot(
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
        self.preset.on_update(lambda _: self._apply_preset())
        for h in (self.speed_w, self.height_w, self.stay_up_w):
            h.on_update(lambda _: self._on_weights())
        for h in (self.samples, self.steps, self.scale):
            h.on_update(lambda _: self.refresh())
        run.on_click(lambda _: self.run())
        pause.on_click(lambda _: self.pause())
        reset.on_click(lambda _: self.reset())
        self.record.on_update(lambda _: self._toggle_recording())

    def _apply_preset(self) -> None:
        name = self.preset.value
        if name in HOPPER_PRESETS:
            self._syncing = True
            try:
                self.speed_w.value, self.height_w.value, self.stay_up_w.value = HOPPER_PRESETS[name]
                sc = HOPPER_SCENARIOS[name]
                if sc.scale > 0:  # the scale, replan interval and held dims its scenario is measured with
                    self.scale.value = sc.scale
                self.replan.value, self.hold_vx.value = sc.replan_every, "vx" in sc.held_dims
            finally:
                self._syncing = False
            self.refresh()

    def _on_weights(self) -> None:
        if getattr(self, "_syncing", False):
            return
        match = [k for k, v in HOPPER_PRESETS.items() if np.allclose(v, self.weights())]
        self.preset.value = match[0] if match else "(custom)"
        self.refresh()

    def weights(self) -> HopperWeights:
        return HopperWeights(float(self.speed_w.value), float(self.height_w.value), float(self.stay_up_w.value))

    def goal_spec(self) -> str:
        return hopper_goal_spec(self.weights())

    def settings(self) -> SamplerSettings:
        return SamplerSettings(
            samples=int(self.samples.value), method="ddim", steps=int(self.steps.value), scale=float(self.scale.value)
        )

    # -- planning ------------------------------------------------------------------------------
    def refresh(self) -> None:
        spec = self.goal_spec()
        self.spec_text.content = f"goal: `{spec or '(none)'}`"
        self.recording.event(self.env_step, f"goal: {spec or '(none)'}")
        self.request_plan()

    def request_plan(self) -> None:
        self._requested_at = self.env_step
        self.worker.submit(self._plan_job)

    def _plan_job(self) -> None:
        goal = parse_goal(self.goal_spec(), self.dims)
        with self.lock:
            state, step, x = self.state.copy(), self.env_step, self.x
        with self.shared.plan_lock:
            plan = sample_plans(self.shared.planner, goal, state[None], self.settings(), seed=None)
        if not np.isfinite(plan.energy[0]).any():
            raise DogError(f"goal {goal.to_spec()!r} gave no finite energy for any plan")
        with self.lock:
            self.last_plan = plan
            self._followed = (plan.best()[0], step)
        self.recording.replan(step, plan, goal.to_spec(), self.settings().describe())
        if not self.closed:
            self._draw_plan(plan, x)

    # -- drawing -------------------------------------------------------------------------------
    def _build_body(self) -> None:
        sc = self.client.scene
        sc.set_up_direction("+z")
        floor = trimesh.creation.box(extents=(80.0, 2.0, 0.02))
        floor.apply_translation((38.0, 0.0, -0.01))
        floor.visual = trimesh.visual.ColorVisuals(floor, vertex_colors=np.tile([60, 80, 100, 255], (8, 1)))
        sc.add_mesh_trimesh("/world/floor", floor)
        stripes = np.array([[[k, -1.0, 0.001], [k, 1.0, 0.001]] for k in range(-2, 79)], np.float32)
        sc.add_line_segments("/world/metres", stripes, (120, 140, 160), thickness=0.01)
        self.body = []
        for r, half in zip(self.poser.radii, self.poser.half_lengths):
            mesh = trimesh.creation.capsule(height=2 * float(half), radius=float(r), count=[12, 12])
            mesh.visual = trimesh.visual.ColorVisuals(
                mesh, vertex_colors=np.tile([*BODY_RGB, 255], (len(mesh.vertices), 1))
            )
            self.body.append(mesh)
        self.body_handles = [sc.add_mesh_trimesh(f"/hopper/{n}", m) for n, m in zip(self.poser.names, self.body)]

    def _draw_body(self) -> None:
        d = self.poser.data
        self.poser.segments(self.x, self.state)  # runs the kinematics into poser.data
        quat = np.zeros(4)
        for h, g in zip(self.body_handles, self.poser.geoms):
            mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
            h.position, h.wxyz = tuple(d.geom_xpos[g]), tuple(quat)
        cam = self.client.camera
        try:
            cam.look_at = (self.x, 0.0, 0.8)
            cam.position = (self.x + 0.5, -4.0, 1.4)
        except Exception:  # noqa: BLE001 - a camera not yet known to the client
            pass

    def _draw_plan(self, plan: Plan, x0: float) -> None:
        plans, energy = plan.plans[0], plan.energy[0]
        ghosts = self.poser.plan_segments(x0, plans[plan.chosen[0]], self.dt, every=4)
        sc = self.client.scene
        sc.add_line_segments("/session/ghosts", ghosts.reshape(-1, 2, 3), GHOST_RGB, thickness=0.02)
        vx = plans[..., 5].astype(np.float64)
        x = x0 + np.concatenate(
            [np.zeros((len(plans), 1)), np.cumsum(0.5 * (vx[:, 1:] + vx[:, :-1]) * self.dt, axis=1)], 1
        )
        torso = np.stack([x, np.full_like(x, 0.3), plans[..., 0]], axis=-1).astype(np.float32)
        seg = np.stack([torso[:, :-1], torso[:, 1:]], axis=2).reshape(-1, 2, 3)
        cols = np.repeat(energy_colors(energy)[:, None, :], plans.shape[1] - 1, axis=1).reshape(-1, 3)
        sc.add_line_segments("/session/plans", seg, np.repeat(cols[:, None], 2, axis=1), thickness=0.008)
        mean_vx, mean_z = float(plans[..., 5].mean()), float(plans[..., 0].mean())
        self.status.content = (
            f"plan: {plan.seconds * 1000:.0f} ms, {len(plans)} samples; planned vx {mean_vx:.2f} m/s, z {mean_z:.2f} m"
            + (" (running)" if self.running else "")
        )

    def show_error(self, e: BaseException) -> None:
        msg = str(e) if isinstance(e, DogError) else f"{type(e).__name__}: {e}"
        self.client.add_notification("Error", msg, auto_close_seconds=6.0, color="red")
        self.status.content = f"error: {msg}"

    # -- recording -----------------------------------------------------------------------------
    def _toggle_recording(self) -> None:
        if self.record.value and self.recording.toggled is None:
            path = self.recording.start_toggle()
            if path is None:
                self.record.value = False
                return
            self.recording.event(self.env_step, f"goal: {self.goal_spec() or '(none)'}")
            self.recording.step(self.env_step, self.state, None, {})
            self.client.add_notification("Recording", f"to {path}", auto_close_seconds=4.0)
        elif not self.record.value and self.recording.toggled is not None:
            path = self.recording.stop_toggle()
            if path is not None:
                self.client.send_file_download(path.name, path.read_bytes())
                self.client.add_notification("Recording saved", f"{path} (downloading)", auto_close_seconds=6.0)

    # -- rollouts (Run / Pause / Reset: RolloutControls) ----------------------------------------
    def _rollout_goal(self) -> tuple[str, list]:
        return self.goal_spec(), []

    def _reset_world(self) -> None:
        with self.lock:
            self._new_world()
            self._series = {"t": [], "vx": [], "z": []}
        self._draw_body()

    def _step_rollout(self) -> str | None:
        if not self._advance():
            return None
        self.client.add_notification("Fell", f"after {self.sim_time:.2f} s", auto_close_seconds=5.0, color="red")
        return "fell"

    def _advance(self) -> bool:
        """One env step with closed-loop replanning; returns whether the hopper fell."""
        if self._followed is None:
            self.request_plan()
            self.worker.wait_idle(timeout=60.0)
        elif self.env_step - self._requested_at >= int(self.replan.value) and not self.worker.busy:
            self.request_plan()
        with self.lock:
            if self._followed is None:
                raise DogError("no plan to follow yet")
            plan, planned_at = self._followed
            state = self.state.copy()
        planner = self.shared.planner
        due = due_plan_step(self.env_step - planned_at, planner.stride, planner.horizon, HOPPER.waypoint_lookahead)
        held = (HOPPER.dim_index("vx"),) if self.hold_vx.value else ()
        waypoint = held_waypoints(plan[due], state, held)  # as the headless agent
        act = self.shared.executor.act(torch.from_numpy(state[None]), torch.from_numpy(waypoint[None])).numpy()[0]
        _, fell = self.world.step(0, act.astype(np.float64))
        with self.lock:
            self.env_step += 1
            self.sim_time += self.dt
            self.state = self.world.observe()[0]
            self.x = float(self.world.x()[0])
        self.recording.step(self.env_step, self.state, act, {})
        if self.env_step % 2 == 0 or fell:
            self._draw_body()
        if self.env_step % 10 == 0:
            s = self._series
            s["t"].append(self.sim_time)
            s["vx"].append(float(self.state[5]))
            s["z"].append(float(self.state[0]))
            self.plot.data = (np.array(s["t"]), np.array(s["vx"]), np.array(s["z"]))
        return fell

    def close(self) -> None:
        self.closed = True
        self.stop_rollout("tab closed")
        self.worker.stop()
        self.recording.close(self.env_step)
