"""One browser tab's session: its goal rows, obstacles, sampler settings, rollout, GUI and scene nodes.

All planning goes through `dog_core` (guided sampling, the agent's executor); this module turns
clicks and widgets into goal rows and settings and draws what comes back. Planning runs on the
session's `LatestWins` worker, so the viser callback threads never block and a newer request
supersedes a pending one. Rollouts run on their own thread at up to real time (one env step per
0.01 s), replanning in the loop.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import viser

from dog_core.envs.point_maze import PARTICLE_RADIUS, PointMazeEnv
from dog_core.errors import DogError
from dog_core.evaluation.scenarios import BASE_SCALE, PAPER_START, SCENARIOS
from dog_core.models.executor import PDController
from dog_core.planning.agent import AgentConfig, due_plan_step, warm_start_plans
from dog_core.planning.guided import Plan, SamplerSettings, sample_plans
from dog_core.planning.waypoints import position_velocity_pairs, with_path_velocities
from dog_core.recording import RerunRecorder, energy_colors
from dog_core.shapes import Box, Circle
from playground import goal_rows as gr
from playground.rollout_controls import SECONDS_X, RolloutControls
from playground.session_recording import SessionRecording
from playground.world_meshes import ray_floor_hit, screen_ray

PLAN_Z = 0.02
FAN_EVERY = 4
"""The plan fan draws each plan through every 4th step (and its last): 64 plans x 16 segments
instead of 64 x 63. A software-rendered page (chromium without a GPU) spends ~0.04 ms per drawn
segment per frame, so the full fan held each redraw ~120 ms longer (README, "Interactive-rate
replanning"); the plans are smooth at that resolution, and the chosen plan is drawn in full."""


def plan_fan_segments(xy: np.ndarray, every: int = FAN_EVERY) -> np.ndarray:
    """[N, H, 2] plans -> [N, S, 2, 3] line segments through every `every`-th step and the last."""
    keep = list(range(0, xy.shape[1], every))
    if keep[-1] != xy.shape[1] - 1:
        keep.append(xy.shape[1] - 1)
    pts = xy[:, keep]
    seg = np.zeros((xy.shape[0], len(keep) - 1, 2, 3), dtype=np.float32)
    seg[:, :, 0, :2], seg[:, :, 1, :2] = pts[:, :-1], pts[:, 1:]
    seg[..., 2] = PLAN_Z
    return seg


DEFAULT_SAMPLER = SamplerSettings(samples=64, method="ddim", steps=10, scale=0.07, through_model=True)
"""The Sampler panel's initial values: `python -m dog_core bench` on the playground's fast planner
found `warm-ddim10-s0.67` the fastest configuration within 3 points of the paper-faithful
reference (README, "Interactive-rate replanning": DDIM 10 through the model, warm replans
re-noised to 50%, guidance at 2/3 of each scenario's scale; ~90 ms per 64-plan warm replan,
~200 ms for a new goal's cold plan). Its scale 0.0667 is rounded to the slider's step."""
PRESET_SCALE = DEFAULT_SAMPLER.scale / BASE_SCALE
"""A preset sets its scenario's scale times this, as the bench runs each scenario for a configuration."""
PREVIEW = SamplerSettings(method="ddim", steps=3, scale=0.3, through_model=False)
"""A new goal is answered twice: first by this cheap sampler (3 DDIM steps, gradient on x0_hat,
~40 ms for 64 plans with the fast planner: the bench's `ddim3-x0` at twice its scale, whose chosen plan passed within
0.5 of the target in 92% of 24 open-loop tries from the maze centre, against 79% at its scale),
drawn at once, then by the Sampler panel's settings, which replace it unless a newer request
came in first. Seeded, so a preview is the same for the same state and goal."""
DEFAULT_WARM = AgentConfig.warm_start
"""While running, replans start from the last plans, as the headless agent's do: with DDIM 10
through the model that keeps the ball on the route it chose (README, zero-shot and hybrid)."""
PRESETS = {name: s.goal for name, s in SCENARIOS.items()}
DT = 0.01
REACHED = 0.5
PATH_VELOCITY = AgentConfig().path_velocity  # waypoints as the headless agent makes them


@dataclass
class Shared:
    """What every session uses: the layout, planner and executor (loaded once), and recording."""

    layout: object
    planner: object
    executor: object
    plan_lock: threading.Lock
    make_recorder: Callable[[Path, str], RerunRecorder]
    """Opens a recorder of this scene at a path, with a recording name."""
    rollouts_dir: Path
    recordings_dir: Path
    recorder: RerunRecorder | None = None
    """The server-wide `--record` file, if any."""


class Session(RolloutControls):
    """Everything one client sees and does."""

    def __init__(self, client: viser.ClientHandle, shared: Shared) -> None:
        from playground.latest_wins import LatestWins

        self.client, self.shared = client, shared
        self.dims = shared.planner.state_dims
        self.lock = threading.RLock()
        self.rows: list[gr.TermRow] = gr.rows_from_spec("reach:x=5,y=5,at=any", self.dims)
        self.start = np.array([*PAPER_START, 0.0, 0.0], dtype=np.float32)
        self.state = self.start.copy()
        self.history: list[np.ndarray] = [self.state.copy()]
        self.pending_box_corner: tuple[float, float] | None = None
        self.last_plan: Plan | None = None
        self.last_latency_ms: float | None = None
        self.sim_time = 0.0
        self.env = PointMazeEnv(shared.layout)
        self.closed = False
        self._pairs = position_velocity_pairs(shared.planner)
        # The plan the agent follows: its chosen plan and the env step whose state it started from.
        self._followed: tuple[np.ndarray, int] | None = None
        self.env_step = 0
        self._requested_at = -(10**9)
        self._series: dict[str, list[float]] = {"t": []}
        self._nodes: dict[str, object] = {}
        self._n_obstacles_drawn = 0
        self._handles: dict[str, object] = {}
        self._dragged_at: dict[str, float] = {}
        self._syncing = False
        self.worker = LatestWins(f"plan-{client.client_id}", on_error=self.show_error)
        self.recording = SessionRecording(
            client.client_id,
            shared.make_recorder,
            shared.recorder,
            shared.rollouts_dir,
            shared.recordings_dir,
            on_error=self._recording_error,
        )
        self._in_force: dict[str, float] = {}
        self._last_plan_key: tuple[str, int, int] | None = None
        self._logged_spec: str | None = None
        self._logged_obstacles: list = []
        self._build_gui()
        self._draw_static()
        self.refresh()

    # -- GUI ---------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Goal"):
            self.preset = gui.add_dropdown("Preset", ["(custom)", *PRESETS], initial_value="to-destination")
            self.spec_text = gui.add_text("Spec", initial_value=gr.spec_of(self.rows, self.dims))
            self.terms_folder = gui.add_folder("Terms")
        with gui.add_folder("Draw"):
            self.mode = gui.add_dropdown("Click sets", ["target", "circle", "box", "waypoint"], initial_value="target")
            self.radius = gui.add_slider("Circle radius", 0.1, 1.5, 0.05, 0.5)
            self.solid = gui.add_checkbox("Solid obstacles", True)
            self.drag = gui.add_checkbox("Drag handles", True, hint="drag the target and obstacles in the 3D view")
            clear = gui.add_button("Clear obstacles")
            clear_path = gui.add_button("Clear waypoints")
        with gui.add_folder("Sampler"):
            d = DEFAULT_SAMPLER
            self.samples = gui.add_slider("Samples", 4, 256, 4, d.samples)
            self.steps = gui.add_slider("Diffusion steps", 1, 100, 1, d.steps)
            self.scale = gui.add_slider("Guidance scale", 0.0, 1.0, 0.01, d.scale)
            self.gradient = gui.add_dropdown(
                "Gradient",
                ["on x0_hat", "through model"],
                initial_value="through model" if d.through_model else "on x0_hat",
            )
            self.warm = gui.add_checkbox(
                "Warm-start replans", DEFAULT_WARM, hint="while running: refine the last plans"
            )
            self.grad_norm = gui.add_dropdown("Gradient norm", ["unit", "raw", "clip"], initial_value="unit")
            self.replan = gui.add_slider("Replan every (steps)", 1, 100, 1, 25)
            self.method = gui.add_dropdown("Method", ["guided", "sample-and-rank"], initial_value="guided")
            self.actor = gui.add_dropdown("Actor", ["executor", "PD controller"], initial_value="executor")
        with gui.add_folder("Run") as self.run_folder:
            run, pause, step, reset = (gui.add_button(n) for n in ("Run", "Pause", "Step", "Reset"))
            self.record = gui.add_checkbox("Record session", False, hint="record to a new .rrd; download it on stop")
            self.status = gui.add_markdown("ready")
            self.legend = gui.add_markdown("")
            self.energy_plot = self._make_energy_plot(["total"])
            self.speed_plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1)),
                series=(viser.uplot.Series(label="t (s)"), viser.uplot.Series(label="speed (m/s)", stroke="teal")),
                title="speed",
                aspect=2.0,
                scales=SECONDS_X,
            )
        self._term_handles: list = []
        self._param_handles: list = []  # one text box per row: the term's parameters, editable
        self._remove_buttons: list = []
        self._rebuild_term_rows()

        self.preset.on_update(lambda _: self._apply_preset())
        self.spec_text.on_update(lambda _: self._apply_spec_text())
        self.drag.on_update(lambda _: self._draw_handles())
        for h in (self.samples, self.steps, self.scale, self.grad_norm, self.gradient, self.method, self.solid):
            h.on_update(lambda _: self.refresh())
        clear.on_click(lambda _: self._edit_rows(lambda rows: gr.without_kind(rows, "avoid")))
        clear_path.on_click(lambda _: self._edit_rows(lambda rows: gr.without_kind(rows, "follow")))
        run.on_click(lambda _: self.run())
        pause.on_click(lambda _: self.pause())
        step.on_click(lambda _: self.step_once())
        reset.on_click(lambda _: self.reset())
        self.record.on_update(lambda _: self._toggle_recording())
        self.client.scene.on_click()(self.on_scene_click)
        self.client.scene.on_rect_select(modifier="shift")(self.on_rect_select)

    def _rebuild_term_rows(self) -> None:
        for h in self._term_handles + self._param_handles + self._remove_buttons:
            h.remove()
        self._term_handles, self._param_handles, self._remove_buttons = [], [], []
        from dog_core.goals.goal import parse_term

        with self.terms_folder:
            for k, row in enumerate(self.rows):
                term = parse_term(row.spec, self.dims)
                lo, hi = term.weight_bounds
                enabled = self.client.gui.add_checkbox(row.spec[:40], row.enabled)
                weight = self.client.gui.add_slider(
                    f"w {k}: {row.kind}", lo, hi, (hi - lo) / 100, min(max(row.weight, lo), hi)
                )
                enabled.on_update(lambda ev, k=k: self._set_row(k, enabled=ev.target.value))
                weight.on_update(lambda ev, k=k: self._set_row(k, weight=float(ev.target.value)))
                params = self.client.gui.add_text(f"params {k}: {row.kind}", initial_value=gr.params_of(row))
                params.on_update(lambda ev, k=k: self._set_params(k, ev.target.value))
                remove = self.client.gui.add_button(f"remove {k}: {row.kind}", color="gray")
                remove.on_click(lambda _, k=k: self.remove_row(k))
                self._term_handles += [enabled, weight]
                self._param_handles.append(params)
                self._remove_buttons.append(remove)

    def remove_row(self, k: int) -> None:
        """Delete term row k (its remove button): an obstacle, the target, the path, any term."""
        self._edit_rows(lambda rows: rows[:k] + rows[k + 1 :])

    def _set_params(self, k: int, text: str) -> None:
        """A row's parameter box was edited: re-parse that term; a bad edit is refused and undone."""
        with self.lock:
            if k >= len(self.rows) or text == gr.params_of(self.rows[k]):
                return  # unchanged (or the echo of the server writing the box itself)
            try:
                edited = gr.with_params(self.rows, k, text, self.dims)
            except DogError as e:
                edited, old = None, gr.params_of(self.rows[k])
                error = e
        if edited is None:
            self.show_error(error)
            self._param_handles[k].value = old
            return
        if self.solid.value and any(self._covers_agent(s) for s in gr.obstacles_of(edited, self.dims)):
            self.client.add_notification("Not changed", "that obstacle would cover the agent.", color="red")
            self._param_handles[k].value = gr.params_of(self.rows[k])
            return
        self._edit_rows(lambda _: edited)

    def _covers_agent(self, shape) -> bool:
        return shape.distance(float(self.state[0]), float(self.state[1])) < PARTICLE_RADIUS

    def _set_row(self, k: int, **changes) -> None:
        with self.lock:
            if k < len(self.rows):
                self.rows[k] = replace(self.rows[k], **changes)
        self._sync_spec_text()
        self.refresh()

    def _edit_rows(self, edit, rebuild: bool = True) -> None:
        """Apply `edit` to the rows. Where only numbers changed (a click moving the target, a drag)
        the row widgets stay and just relabel; `rebuild=False` skips even that (mid-drag)."""
        with self.lock:

            def shape(rows):
                return [(r.kind, r.weight, r.enabled) for r in rows]

            before = shape(self.rows)
            self.rows = edit(self.rows)
            same_rows = shape(self.rows) == before and len(self._term_handles) == 2 * len(self.rows)
        self.preset.value = "(custom)"
        if rebuild and not same_rows:
            self._rebuild_term_rows()
        elif rebuild:
            for row, enabled, params in zip(self.rows, self._term_handles[::2], self._param_handles):
                enabled.label = row.spec[:40]
                if params.value != gr.params_of(row):
                    params.value = gr.params_of(row)
        self._sync_spec_text()
        self.refresh()

    def _sync_spec_text(self) -> None:
        spec = gr.spec_of(self.rows, self.dims)
        if self.spec_text.value != spec:
            self._syncing = True
            self.spec_text.value = spec

    def _apply_spec_text(self) -> None:
        if self._syncing:
            self._syncing = False
            return
        try:
            rows = gr.rows_from_spec(self.spec_text.value, self.dims)
        except DogError as e:
            self.show_error(e)
            return
        self._edit_rows(lambda _: rows)

    def _apply_preset(self) -> None:
        name = self.preset.value
        if name in PRESETS:
            rows = gr.rows_from_spec(PRESETS[name], self.dims)
            self.scale.value = round(SCENARIOS[name].scale * PRESET_SCALE, 2)  # as the bench measures it
            self.warm.value = SCENARIOS[name].warm_start
            self._edit_rows(lambda _: rows)
            self.preset.value = name

    # -- clicks --------------------------------------------------------------------------------
    def on_scene_click(self, event: viser.SceneClickEvent) -> None:
        hit = ray_floor_hit(event.ray_origin, event.ray_direction, z=0.0)
        if hit is None or not self.shared.layout.is_free_point(hit[0], hit[1]):
            self.client.add_notification(
                "Outside the maze", "That click did not land on the maze floor.", auto_close_seconds=3.0, color="yellow"
            )
            return
        x, y = hit
        mode = self.mode.value
        if mode == "target":
            self._edit_rows(lambda rows: gr.with_target(rows, x, y))  # replans at once, running or not
        elif mode == "circle":
            self._add_obstacle(Circle(x, y, float(self.radius.value)))
        elif mode == "box":
            if self.pending_box_corner is None:
                self.pending_box_corner = (x, y)
                self.client.add_notification("Box", "Now click the opposite corner.", auto_close_seconds=3.0)
            else:
                (ax, ay), self.pending_box_corner = self.pending_box_corner, None
                try:
                    shape = Box(min(ax, x), min(ay, y), max(ax, x), max(ay, y))
                except DogError as e:
                    self.show_error(e)
                    return
                self._add_obstacle(shape)
        else:
            self._edit_rows(lambda rows: gr.with_waypoint(rows, x, y))

    def on_rect_select(self, event) -> None:
        """Shift + drag a rectangle on the floor: a box obstacle covering what the rectangle shows."""
        cam = self.client.camera
        (u0, v0), (u1, v1) = event.screen_min, event.screen_max
        hits = []
        for u, v in ((u0, v0), (u1, v0), (u0, v1), (u1, v1)):
            origin, direction = screen_ray(cam.position, cam.wxyz, cam.fov, cam.aspect, u, v)
            hits.append(ray_floor_hit(origin, direction, z=0.0))
        if any(h is None for h in hits):
            self.client.add_notification(
                "Not added", "The rectangle must lie on the floor.", auto_close_seconds=3.0, color="yellow"
            )
            return
        xs, ys = [h[0] for h in hits], [h[1] for h in hits]
        bx0, by0, bx1, by1 = self.shared.layout.bounds
        try:
            box = Box(
                round(max(min(xs), bx0), 3),
                round(max(min(ys), by0), 3),
                round(min(max(xs), bx1), 3),
                round(min(max(ys), by1), 3),
            )
        except DogError as e:
            self.show_error(e)
            return
        self._add_obstacle(box)

    def _add_obstacle(self, shape) -> None:
        if self.solid.value and self._covers_agent(shape):
            self.client.add_notification(
                "Not added", f"{shape.to_spec()} would cover the agent.", auto_close_seconds=4.0, color="red"
            )
            return
        self._edit_rows(lambda rows: gr.with_obstacle(rows, shape))

    # -- planning ------------------------------------------------------------------------------
    def settings(self) -> SamplerSettings:
        scale = 0.0 if self.method.value == "sample-and-rank" else float(self.scale.value)
        return SamplerSettings(
            samples=int(self.samples.value),
            method="ddim",
            steps=int(self.steps.value),
            scale=scale,
            grad_norm=self.grad_norm.value,
            through_model=self.gradient.value == "through model",
            warm_fraction=DEFAULT_SAMPLER.warm_fraction,
        )

    def refresh(self) -> None:
        """Redraw goal markers now and request a new plan in the background (latest wins)."""
        self._log_goal_changes()
        self._draw_goal_markers()
        self.status.content = "planning..." + (" (running)" if self.running else "")
        self.request_plan()

    def request_plan(self) -> None:
        self._requested_at = self.env_step
        self.worker.submit(self._plan_job)

    def _plan_job(self) -> None:
        """Plan from the current state; the rollout switches to it, skipping the steps that passed."""
        with self.lock:
            goal = gr.build_goal(self.rows, self.dims)
            state, step = self.state.copy(), self.env_step
        init = self._warm_init(goal, state, step)
        if init is None and self._preview(goal, state) and self.worker.has_pending:
            return  # a newer request supersedes this one; its own plan follows
        plan = self._plan(goal, state, step, init)
        c = int(plan.chosen[0])
        with self.lock:
            self._followed = (with_path_velocities(plan.best()[0], *self._pairs, PATH_VELOCITY), step)
            self._in_force = {"total": float(plan.energy[0, c])} | {k: float(v[0, c]) for k, v in plan.terms.items()}
        self.recording.replan(step, plan, goal.to_spec(), self.settings().describe())
        if not self.closed:  # a plan that finishes after its tab closed has no page to go to
            self._draw_plan(plan)

    def _preview(self, goal, state: np.ndarray) -> bool:
        """Draw the cheap `PREVIEW` distribution first when the panel's own settings are slow
        (gradient through the model) and someone waits: any request while paused, a changed goal
        while running. Returns whether it drew one. It is neither followed nor recorded."""
        settings = self.settings()
        if not settings.through_model or settings.scale == 0 or not goal.terms:
            return False
        if self.running and self._last_plan_key is not None and self._last_plan_key[0] == goal.to_spec():
            return False  # the rollout's own replan of an unchanged goal: no one is waiting on it
        quick = replace(PREVIEW, samples=settings.samples, grad_norm=settings.grad_norm, clip=settings.clip)
        history = self._history(goal)
        with self.shared.plan_lock:
            plan = sample_plans(self.shared.planner, goal, state[None], quick, seed=0, history=history)
        if not self.closed:
            self._draw_plan(plan, f"preview: {plan.seconds * 1000:.0f} ms (3 steps on x0_hat), refining...")
        return True

    def _warm_init(self, goal, state: np.ndarray, step: int) -> np.ndarray | None:
        """While running with warm starts on: the last plans shifted by the steps since and moved
        onto the ball, if they were made for this goal and sample count (a new goal or setting
        starts cold)."""
        last, since = self.last_plan, self._last_plan_key
        if not (self.running and self.warm.value and last is not None and since is not None):
            return None
        spec, samples, planned_at = since
        if spec != goal.to_spec() or samples != int(self.samples.value):
            return None
        planner = self.shared.planner
        return warm_start_plans(
            last.plans, step - planned_at, planner.stride, state[None].astype(np.float32), *self._pairs
        )

    def _history(self, goal) -> torch.Tensor | None:
        """The executed path so far, for goals that need it (path length)."""
        return torch.from_numpy(np.array(self.history, dtype=np.float32)) if goal.needs_history else None

    def _plan(self, goal, state, step: int, init: np.ndarray | None = None) -> Plan:
        history = self._history(goal)
        with self.shared.plan_lock:  # the model is shared; torch threads are better used by one call
            plan = sample_plans(
                self.shared.planner, goal, state[None], self.settings(), seed=None, history=history, init=init
            )
        self.last_plan, self.last_latency_ms = plan, plan.seconds * 1000
        self._last_plan_key = (goal.to_spec(), int(self.samples.value), step)
        return plan

    # -- drawing -------------------------------------------------------------------------------
    def _draw_static(self) -> None:
        sc = self.client.scene
        self.agent = sc.add_icosphere(
            "/session/agent", radius=PARTICLE_RADIUS, color=(30, 100, 230), position=(*self.state[:2], 0.0)
        )
        sc.add_icosphere("/session/start", radius=0.06, color=(60, 200, 60), position=(*self.start[:2], 0.0))
        self.trail = None
        self.plan_lines = None

    def _draw_goal_markers(self) -> None:
        sc = self.client.scene
        target = gr.target_of(self.rows, self.dims)
        if target is not None:
            self._nodes["/session/target"] = sc.add_cylinder(
                "/session/target", radius=0.15, height=0.02, color=(230, 60, 60), position=(*target, 0.0)
            )
        else:
            self._remove("/session/target")
        for k, shape in enumerate(gr.obstacles_of(self.rows, self.dims)):
            name = f"/session/obstacles/{k}"
            opacity = 0.9 if self.solid.value else 0.35
            if isinstance(shape, Circle):
                self._nodes[name] = sc.add_cylinder(
                    name,
                    radius=shape.r,
                    height=0.4,
                    color=(204, 51, 51),
                    opacity=opacity,
                    position=(shape.cx, shape.cy, 0.0),
                )
            else:
                self._nodes[name] = sc.add_box(
                    name,
                    color=(204, 51, 51),
                    dimensions=(shape.x1 - shape.x0, shape.y1 - shape.y0, 0.4),
                    opacity=opacity,
                    position=((shape.x0 + shape.x1) / 2, (shape.y0 + shape.y1) / 2, 0.0),
                )
        n = len(gr.obstacles_of(self.rows, self.dims))
        for k in range(n, self._n_obstacles_drawn):
            self._remove(f"/session/obstacles/{k}")
        self._n_obstacles_drawn = n
        self._draw_handles()
        path = gr.path_of(self.rows, self.dims)
        if len(path) >= 2:
            pts = np.array([[(*a, PLAN_Z), (*b, PLAN_Z)] for a, b in zip(path[:-1], path[1:])], dtype=np.float32)
            self._nodes["/session/path"] = sc.add_line_segments("/session/path", pts, (250, 200, 40), thickness=0.03)
        else:
            self._remove("/session/path")

    def _draw_handles(self) -> None:
        """A drag gizmo (xy only) on the target and on each obstacle; dragging edits the goal rows."""
        with self.lock:
            wanted: dict[str, tuple[float, float]] = {}
            target = gr.target_of(self.rows, self.dims)
            if target is not None:
                wanted["target"] = target
            for k, shape in enumerate(gr.obstacles_of(self.rows, self.dims)):
                x0, y0, x1, y1 = shape.bounds
                wanted[f"obstacle{k}"] = ((x0 + x1) / 2, (y0 + y1) / 2)
        if not self.drag.value:
            wanted = {}
        bx0, by0, bx1, by1 = self.shared.layout.bounds
        for key in list(self._handles):
            if key not in wanted:
                self._handles.pop(key).remove()
        for key, (x, y) in wanted.items():
            handle = self._handles.get(key)
            if handle is None:
                handle = self.client.scene.add_transform_controls(
                    f"/session/handles/{key}",
                    scale=0.5,
                    active_axes=(True, True, False),
                    disable_rotations=True,
                    translation_limits=((bx0, bx1), (by0, by1), (0.0, 0.0)),
                    position=(x, y, 0.05),
                )
                handle.on_update(lambda ev, key=key: self._on_drag(key, ev.target))
                self._handles[key] = handle
            elif time.perf_counter() - self._dragged_at.get(key, -1e9) > 0.5:  # not while the user drags it
                if np.hypot(handle.position[0] - x, handle.position[1] - y) > 1e-3:
                    handle.position = (x, y, 0.05)

    def _on_drag(self, key: str, handle) -> None:
        """Move the target or obstacle `key` to where its gizmo is; refuse spots it cannot go."""
        self._dragged_at[key] = time.perf_counter()
        x, y = float(handle.position[0]), float(handle.position[1])
        if key == "target":
            if not self.shared.layout.is_free_point(x, y):
                self.status.content = "the target cannot go there (not on the free floor)"
                return
            self._edit_rows(lambda rows: gr.with_target(rows, x, y), rebuild=False)
            return
        k = int(key.removeprefix("obstacle"))
        with self.lock:
            moved = gr.with_obstacle_moved(self.rows, k, x, y)
            shape = gr.obstacles_of(moved, self.dims)[k]
        if self.solid.value and self._covers_agent(shape):
            self.status.content = f"{shape.to_spec()} would cover the agent"
            return
        self._edit_rows(lambda _: moved, rebuild=False)

    def _remove(self, name: str) -> None:
        handle = self._nodes.pop(name, None)
        if handle is not None:
            handle.remove()

    def _draw_plan(self, plan: Plan, status: str | None = None) -> None:
        plans, energy = plan.plans[0], plan.energy[0]
        n = plans.shape[0]
        xy = plans[:, :, :2]
        seg = plan_fan_segments(xy)
        colors = np.repeat(energy_colors(energy)[:, None, None, :], seg.shape[1], axis=1).repeat(2, axis=2)
        sc = self.client.scene
        points, cols = seg.reshape(-1, 2, 3), colors.reshape(-1, 2, 3)
        if self.plan_lines is None:
            self.plan_lines = sc.add_line_segments("/session/plans", points, cols, thickness=0.015)
        else:
            self.plan_lines.points, self.plan_lines.colors = points, cols
        best = plan_fan_segments(xy[plan.chosen[0]][None], every=1)[0]
        sc.add_line_segments(
            "/session/chosen", best + np.array([0, 0, 0.005], np.float32), (255, 255, 255), thickness=0.04
        )
        ends = np.concatenate([xy[:, -1], np.full((n, 1), PLAN_Z)], axis=1).astype(np.float32)
        sc.add_point_cloud("/session/ends", ends, (240, 60, 60), point_size=0.06, point_shape="circle")
        finite = energy[np.isfinite(energy)]
        self.legend.content = (
            f"plans coloured by energy: **yellow** {finite.min():.3g} (low) ... **purple** {finite.max():.3g} (high); "
            f"white = chosen"
            if len(finite)
            else "no finite energy"
        )
        status = status or f"plan: {plan.seconds * 1000:.0f} ms, {n} samples"
        self.status.content = status + (" (running)" if self.running else "")

    def show_error(self, e: BaseException) -> None:
        msg = str(e) if isinstance(e, DogError) else f"{type(e).__name__}: {e}"
        self.client.add_notification("Error", msg, auto_close_seconds=6.0, color="red")
        self.status.content = f"error: {msg}"
        self.recording.event(self.env_step, f"error shown: {msg}", level="ERROR")

    # -- recording -----------------------------------------------------------------------------
    def _recording_error(self, msg: str) -> None:
        """A recorder failed: say so once; the session goes on without that file."""
        self.client.add_notification("Recording stopped", msg, auto_close_seconds=8.0, color="yellow")
        if self.recording.toggled is None and self.record.value:
            self.record.value = False

    def _log_goal_changes(self) -> None:
        with self.lock:
            spec = gr.spec_of(self.rows, self.dims)
            obstacles = gr.obstacles_of(self.rows, self.dims) if self.solid.value else []
        if spec != self._logged_spec:
            self._logged_spec = spec
            self.recording.event(self.env_step, f"goal: {spec or '(none)'}")
        if obstacles != self._logged_obstacles:
            self._logged_obstacles = obstacles
            self.recording.obstacles(self.env_step, obstacles)

    def _toggle_recording(self) -> None:
        if self.record.value and self.recording.toggled is None:
            path = self.recording.start_toggle()
            if path is None:
                self.record.value = False
                return
            self._logged_spec, self._logged_obstacles = None, []
            self._log_goal_changes()  # the file starts with the goal and obstacles in force
            self.recording.step(self.env_step, self.state, None, self._in_force)
            self.client.add_notification("Recording", f"to {path}", auto_close_seconds=4.0)
        elif not self.record.value and self.recording.toggled is not None:
            path = self.recording.stop_toggle()
            if path is not None:
                self.client.send_file_download(path.name, path.read_bytes())
                self.client.add_notification("Recording saved", f"{path} (downloading)", auto_close_seconds=6.0)

    # -- rollouts (Run / Pause / Reset: RolloutControls) ----------------------------------------
    def _rollout_goal(self) -> tuple[str, list]:
        with self.lock:
            obstacles = gr.obstacles_of(self.rows, self.dims) if self.solid.value else []
            return gr.spec_of(self.rows, self.dims), obstacles

    def _reset_world(self) -> None:
        with self.lock:
            self.state = self.start.copy()
            self.history = [self.state.copy()]
            self.sim_time = 0.0
            self._followed = None
            self.env_step = 0
            self._series = {"t": []}
        self.agent.position = (*self.state[:2], 0.0)
        self._remove("/session/trail")
        self._logged_spec, self._logged_obstacles = None, []

    def step_once(self) -> None:
        if not self.running:
            self._advance()

    def _step_rollout(self) -> str | None:
        if not self._advance():
            return None
        self.client.add_notification(
            "Target reached", f"in {self.sim_time:.2f} s of simulated time", auto_close_seconds=5.0, color="green"
        )
        self.recording.event(self.env_step, f"target reached in {self.sim_time:.2f} s")
        return "target reached"

    def _advance(self) -> bool:
        """One env step with closed-loop replanning; returns whether the target is reached."""
        with self.lock:
            obstacles = gr.obstacles_of(self.rows, self.dims) if self.solid.value else []
            state = self.state.copy()
        if list(self.env.obstacles) != obstacles:
            self.env.reset(options={"start": state, "obstacles": obstacles})
        self.env.data.qpos[:] = state[:2]
        self.env.data.qvel[:] = state[2:]
        stride = self.shared.planner.stride
        if self._followed is None:  # nothing to follow yet: wait for the first plan
            self.request_plan()
            self.worker.wait_idle(timeout=60.0)
        elif self.env_step - self._requested_at >= int(self.replan.value) and not self.worker.busy:
            self.request_plan()  # replan in the background; the agent keeps following the last plan
        with self.lock:
            plan, planned_at = self._followed
        due = due_plan_step(self.env_step - planned_at, stride, self.shared.planner.horizon)
        waypoint = torch.from_numpy(plan[due][None].astype(np.float32))
        actor = PDController() if self.actor.value == "PD controller" else self.shared.executor
        act = actor.act(torch.from_numpy(state[None]), waypoint).numpy()[0]
        obs, _, _, _, _ = self.env.step(act)
        with self.lock:
            self.env_step += 1
            self.state = obs.astype(np.float32)
            self.history.append(self.state.copy())
            self.sim_time += DT
            energies = dict(self._in_force)
        self.recording.step(self.env_step, self.state, act, energies)
        self._draw_rollout()
        target = gr.target_of(self.rows, self.dims)
        return target is not None and float(np.hypot(*(self.state[:2] - np.array(target)))) < REACHED

    def _make_energy_plot(self, terms: list[str]):
        """The chosen plan's energy over time: the weighted total and each term (unweighted)."""
        colors = ["purple", "red", "orange", "green", "blue", "brown", "magenta", "olive"]
        series = [viser.uplot.Series(label="t (s)")] + [
            viser.uplot.Series(label=name, stroke=colors[k % len(colors)], width=2 if k == 0 else 1)
            for k, name in enumerate(terms)
        ]
        self._plotted_terms = list(terms)
        return self.client.gui.add_uplot(
            data=(np.zeros(1), *(np.zeros(1) for _ in terms)),
            series=tuple(series),
            title="energy of the plan in force (total weighted; terms unweighted)",
            aspect=2.0,
            scales=SECONDS_X,
        )

    def _draw_rollout(self) -> None:
        self.agent.position = (*self.state[:2], 0.0)
        hist = np.array(self.history)
        if len(hist) >= 2 and len(hist) % 3 == 0:
            pts = np.zeros((len(hist) - 1, 2, 3), np.float32)
            pts[:, 0, :2], pts[:, 1, :2] = hist[:-1, :2], hist[1:, :2]
            pts[..., 2] = PLAN_Z
            self._nodes["/session/trail"] = self.client.scene.add_line_segments(
                "/session/trail", pts, (90, 170, 255), thickness=0.03
            )
            with self.lock:
                energies = dict(self._in_force) or {"total": 0.0}
            s = self._series
            s["t"].append(self.sim_time)
            s.setdefault("speed", []).append(float(np.hypot(*self.state[2:])))
            terms = ["total", *sorted(k for k in energies if k != "total")]
            for name in terms:  # a term missing for a while (or joining later) leaves NaN gaps
                col = s.setdefault(f"e:{name}", [])
                col.extend([float("nan")] * (len(s["t"]) - 1 - len(col)))
                col.append(energies.get(name, float("nan")))
            t = np.array(s["t"])
            if terms != self._plotted_terms:
                self.energy_plot.remove()
                with self.run_folder:
                    self.energy_plot = self._make_energy_plot(terms)
            self.energy_plot.data = (t, *(np.array(s[f"e:{n}"]) for n in terms))
            self.speed_plot.data = (t, np.array(s["speed"]))

    def close(self) -> None:
        self.closed = True
        self.stop_rollout("tab closed")
        self.worker.stop()
        self.recording.close(self.env_step)
