"""The maze view: a point mass on the maze floor, the goal as term rows edited by clicks and drawings.

The Goal folder holds the term rows (playground/goal_rows.py: the one source of truth for the
target, the obstacles and the path), a preset per scenario and the spec text; the Draw folder says
what a click on the floor adds. The scene shows the agent and its trail, the target, obstacles and
waypoints with drag handles, and the plan distribution as one fan of line segments coloured by
energy. A rollout stops on arrival: when the goal's reach (or partial) terms hold, as in `evaluate`.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import viser

from dog_core.planning.guided import Plan, SamplerSettings
from dog_core.recording import energy_colors
from dog_core.shapes import Circle
from dog_core.worlds.maze.env import PARTICLE_RADIUS, PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from playground import goal_rows as gr
from playground.plan_fan import (
    FAN_STYLE,
    best_plans,
    endpoint_density,
    fan_colors,
    legend,
    plans_and_energy,
    segment_colors,
    set_visible,
)
from playground.rollout_controls import SECONDS_X
from playground.views.maze_goal import MazeGoalPanel
from playground.views.meshes import FLOOR_RGB, OBSTACLE_RGB, WALL_RGB, floor_mesh, geoms_mesh

PLAN_Z = 0.02
DENOISE_GAP = 0.8
"""Metres between the maze and its copy that shows the unguided denoising."""
SELECTED_RGB = (255, 150, 40)
"""The selected obstacle (Delete removes it) is drawn orange, the others red."""
DENSITY_Z = 0.008
"""The endpoint density lies just above the floor, under the plan lines."""
FAN_EVERY = 4
"""The plan fan draws each plan through every 4th step (and its last): 64 plans x 16 segments
instead of 64 x 63. A software-rendered page (chromium without a GPU) spends ~0.04 ms per drawn
segment per frame, so the full fan held each redraw ~120 ms longer (docs/benchmarks.md, "Interactive-rate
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


PAGE_SAMPLES = 64
"""Plans per replan on the page: the world's default sampler, with a fan wide enough to see."""
PREVIEW = SamplerSettings(method="ddim", steps=3, scale=0.3, through_model=False)
"""A new goal is answered twice: first by this cheap sampler (3 DDIM steps, gradient on x0_hat,
~40 ms for 64 plans with the fast planner: the bench's `ddim3-x0` at twice its scale, whose chosen plan passed within
0.5 of the target in 92% of 24 open-loop tries from the maze centre, against 79% at its scale),
drawn at once, then by the Sampler panel's settings, which replace it unless a newer request
came in first. Seeded, so a preview is the same for the same state and goal."""


class MazeView(MazeGoalPanel):
    """What a maze tab shows and edits; the goal rows and their controls are `MazeGoalPanel`'s."""

    label = "DOG Playground"
    preview = PREVIEW
    plot_every = 3

    def __init__(self, session) -> None:
        self.session = session
        self.client, self.world, self.layout = session.client, session.world, session.world.layout
        self.dims = session.dims
        self.lock = session.lock
        super().__init__()
        self._nodes: dict[str, object] = {}
        self._n_obstacles_drawn = 0
        self._speed: list[float] = []
        self.plan_lines = None
        self._fan: dict[str, object] = {}
        """The fan's nodes by name, hidden while the denoising scrubber draws in their place."""
        self.scrubbing = False

    @property
    def env_model(self):
        return PointMazeEnv(self.layout).model

    @staticmethod
    def draw_world(sc: viser.SceneApi, world) -> None:
        """The floor and walls (from the MuJoCo model), into a tab's scene."""
        layout = world.layout
        sc.set_up_direction("+z")
        sc.add_mesh_trimesh("/world/floor", floor_mesh(layout.bounds))
        walls = geoms_mesh(PointMazeEnv(layout).model, "wall_", WALL_RGB)
        if walls is not None:
            sc.add_mesh_trimesh("/world/walls", walls)

    @staticmethod
    def frame_camera(cam, world) -> None:
        """A camera over the whole maze (the server's initial one, or a tab's after a switch)."""
        rows, cols = world.layout.shape
        cx, cy = (rows - 1) / 2, (cols - 1) / 2
        # up, position, then look_at: a tab's camera moves its look_at along with a new position
        cam.up = (0.0, 0.0, 1.0)
        # From the -y side: x grows to the right and y away from the viewer, as in the figures and
        # as a language model is told ("top right" is large x and large y).
        cam.position = (cx, cy - 0.45 * cols, 1.15 * max(rows, cols))
        cam.look_at = (cx, cy, 0.0)

    def sampler_defaults(self) -> SamplerSettings:
        return replace(self.world.sampler_defaults(), samples=PAGE_SAMPLES)

    # -- what the session asks -----------------------------------------------------------------
    def obstacles(self) -> list:
        with self.lock:
            return gr.obstacles_of(self.rows, self.dims) if self.solid.value else []

    def agent_overrides(self) -> dict:
        return {}

    def episodes(self, state: np.ndarray | None, obstacles: list) -> MazeEpisodes:
        if state is None:
            return self.world.episodes(1, 0, obstacles=tuple(s.to_spec() for s in obstacles))
        return MazeEpisodes(PointMazeEnv(self.layout, obstacles=list(obstacles)), state[None])  # velocity kept

    def anchor(self) -> None:
        return None

    def covers_agent(self, shape) -> bool:
        state = self.session.state
        return shape.distance(float(state[0]), float(state[1])) < PARTICLE_RADIUS

    def stop(self, terminated: bool) -> tuple[str, str] | None:
        return None  # the maze ends a rollout only on arrival, the session's test of the goal

    # -- drawing -------------------------------------------------------------------------------
    def build_run_controls(self) -> None:
        gui = self.client.gui
        self.speed_plot = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1)),
            series=(viser.uplot.Series(label="t (s)"), viser.uplot.Series(label="speed (m/s)", stroke="teal")),
            title="speed",
            aspect=2.0,
            scales=SECONDS_X,
        )

    def draw_static(self) -> None:
        sc, state, start = self.client.scene, self.session.state, self.session.start
        self.agent = sc.add_icosphere(
            "/session/agent", radius=PARTICLE_RADIUS, color=(30, 100, 230), position=(*state[:2], 0.0)
        )
        sc.add_icosphere("/session/start", radius=0.06, color=(60, 200, 60), position=(*start[:2], 0.0))

    def draw_goal(self) -> None:
        sc = self.client.scene
        with self.lock:
            target = gr.target_of(self.rows, self.dims)
            shapes = gr.obstacles_of(self.rows, self.dims)
            path = gr.path_of(self.rows, self.dims)
        if target is not None:
            self._nodes["/session/target"] = sc.add_cylinder(
                "/session/target", radius=0.15, height=0.02, color=(230, 60, 60), position=(*target, 0.0)
            )
        else:
            self._remove("/session/target")
        opacity = 0.9 if self.solid.value else 0.35
        for k, shape in enumerate(shapes):
            name = f"/session/obstacles/{k}"
            rgb = SELECTED_RGB if k == self.selected else OBSTACLE_RGB
            if isinstance(shape, Circle):
                self._nodes[name] = sc.add_cylinder(
                    name,
                    radius=shape.r,
                    height=0.4,
                    color=rgb,
                    opacity=opacity,
                    position=(shape.cx, shape.cy, 0.0),
                )
            else:
                self._nodes[name] = sc.add_box(
                    name,
                    color=rgb,
                    dimensions=(shape.x1 - shape.x0, shape.y1 - shape.y0, 0.4),
                    opacity=opacity,
                    position=((shape.x0 + shape.x1) / 2, (shape.y0 + shape.y1) / 2, 0.0),
                )
        for k in range(len(shapes), self._n_obstacles_drawn):
            self._remove(f"/session/obstacles/{k}")
        self._n_obstacles_drawn = len(shapes)
        self._draw_handles()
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
        bx0, by0, bx1, by1 = self.layout.bounds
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

    def _remove(self, name: str) -> None:
        self._fan.pop(name, None)
        handle = self._nodes.pop(name, None)
        if handle is not None:
            handle.remove()

    def draw_plan(self, plan: Plan, anchor=None) -> str:
        """The fan faded by rank, the best plans again thicker, the chosen one thickest, and where
        the plans end as a soft density on the floor (playground/plan_fan.py)."""
        plans, energy = plans_and_energy(plan)
        xy = plans[:, :, :2]
        seg = plan_fan_segments(xy)
        colors = fan_colors(energy, FLOOR_RGB)
        sc = self.client.scene
        points, cols = seg.reshape(-1, 2, 3), segment_colors(colors, seg.shape[1])
        if self.plan_lines is None:
            self.plan_lines = sc.add_line_segments("/session/plans", points, cols, thickness=FAN_STYLE.thin)
        else:
            self.plan_lines.points, self.plan_lines.colors = points, cols
        self._fan["/session/plans"] = self.plan_lines
        best = best_plans(energy)
        lift = np.array([0, 0, 0.003], np.float32)
        self._fan["/session/plans_best"] = sc.add_line_segments(
            "/session/plans_best",
            seg[best].reshape(-1, 2, 3) + lift,
            segment_colors(energy_colors(energy)[best], seg.shape[1]),
            thickness=FAN_STYLE.thick,
        )
        chosen = plan_fan_segments(xy[plan.chosen[0]][None], every=1)[0]
        self._fan["/session/chosen"] = sc.add_line_segments(
            "/session/chosen", chosen + 2 * lift, (255, 255, 255), thickness=FAN_STYLE.chosen
        )
        self._draw_density(xy[:, -1])
        if self.scrubbing:
            self._show_fan(False)
        return f"plan: {plan.seconds * 1000:.0f} ms, {len(plans)} samples"

    def _draw_density(self, ends: np.ndarray) -> None:
        bounds = self.layout.bounds
        x0, y0, x1, y1 = bounds
        self._fan["/session/ends"] = self.client.scene.add_image(
            "/session/ends",
            endpoint_density(ends, bounds),
            render_width=x1 - x0,
            render_height=y1 - y0,
            format="png",
            cast_shadow=False,
            receive_shadow=False,
            position=((x0 + x1) / 2, (y0 + y1) / 2, DENSITY_Z),
        )

    def draw_unguided(self, plan: Plan | None, anchor=None) -> None:
        """The unguided fan from the same noise, in grey under the guided one (None: remove it)."""
        if plan is None:
            self._remove("/session/unguided")
            return
        seg = plan_fan_segments(plan.plans[0][:, :, :2])
        seg[..., 2] -= 0.005
        self._nodes["/session/unguided"] = self._fan["/session/unguided"] = self.client.scene.add_line_segments(
            "/session/unguided", seg.reshape(-1, 2, 3), FAN_STYLE.unguided_rgb, thickness=FAN_STYLE.thin
        )
        if self.scrubbing:
            self._show_fan(False)

    def _show_fan(self, visible: bool) -> None:
        set_visible(self._fan.values(), visible)

    def draw_denoising(self, guided: np.ndarray | None, unguided: np.ndarray | None, energy, anchor=None) -> None:
        """One reverse step's x_t [N, H, D]: the guided fan on the maze (the fan hidden meanwhile),
        each plan in the colour of its final energy, and the unguided one from the same noise in
        grey on a copy of the maze beside it; None closes the scrubber (the fan comes back)."""
        sc, (x0, y0, x1, y1) = self.client.scene, self.layout.bounds
        dy = (y1 - y0) + DENOISE_GAP
        if guided is None:
            if self.scrubbing:
                self.scrubbing = False
                for name in [n for n in self._nodes if n.startswith("/session/denoise")]:
                    self._remove(name)
                self._show_fan(True)
                self.frame_camera(self.client.camera, self.world)
            return
        if not self.scrubbing:
            self.scrubbing = True
            self._show_fan(False)
            copy = {"floor": floor_mesh(self.layout.bounds), "walls": geoms_mesh(self.env_model, "wall_", WALL_RGB)}
            for key, mesh in copy.items():
                if mesh is not None:
                    name = f"/session/denoise/{key}"
                    self._nodes[name] = sc.add_mesh_trimesh(name, mesh, position=(0.0, dy, 0.0))
            for key, text, y in (("guided", "guided", 0.0), ("unguided", "unguided, same noise", dy)):
                name = f"/session/denoise/label_{key}"
                self._nodes[name] = sc.add_label(
                    name, text, position=(x0 - 0.3, (y0 + y1) / 2 + y, 0.3), anchor="bottom-center"
                )
            cam = self.client.camera
            rows, cols = self.layout.shape
            cx, cy = (x0 + x1) / 2, (y0 + y1 + dy) / 2
            cam.up = (0.0, 0.0, 1.0)
            cam.position = (cx - 0.45 * rows, cy, 1.15 * max(rows, cols) + 0.55 * dy)
            cam.look_at = (cx, cy, 0.0)
        seg = plan_fan_segments(guided[:, :, :2], every=2)
        lift = np.array([0, 0, 0.004], np.float32)
        cols_ = segment_colors(fan_colors(energy, FLOOR_RGB), seg.shape[1])
        self._nodes["/session/denoise/guided"] = sc.add_line_segments(
            "/session/denoise/guided", seg.reshape(-1, 2, 3) + lift, cols_, thickness=FAN_STYLE.thin * 1.5
        )
        grey = plan_fan_segments(unguided[:, :, :2], every=2)
        grey[..., 1] += dy
        self._nodes["/session/denoise/unguided"] = sc.add_line_segments(
            "/session/denoise/unguided",
            grey.reshape(-1, 2, 3) + lift,
            FAN_STYLE.unguided_rgb,
            thickness=FAN_STYLE.thin * 1.5,
        )

    def legend(self, plan: Plan, unguided: bool) -> str:
        return legend(plans_and_energy(plan)[1], unguided)

    def draw_state(self, terminated: bool) -> None:
        """The agent where it is and its trail (as often as the session's frame rate)."""
        s = self.session
        self.agent.position = (*s.state[:2], 0.0)
        with self.lock:
            hist = np.array(s.history)
        self._draw_trail(hist)

    def _draw_trail(self, hist: np.ndarray) -> None:
        if len(hist) < 2:
            self._remove("/session/trail")
            return
        pts = np.zeros((len(hist) - 1, 2, 3), np.float32)
        pts[:, 0, :2], pts[:, 1, :2] = hist[:-1, :2], hist[1:, :2]
        pts[..., 2] = PLAN_Z
        self._nodes["/session/trail"] = self.client.scene.add_line_segments(
            "/session/trail", pts, (90, 170, 255), thickness=0.03
        )

    def draw_replay(self, state: np.ndarray, anchor, trail: np.ndarray, anchors: list) -> None:
        """A recorded moment: the agent where it was and its trail up to then."""
        self.agent.position = (*state[:2], 0.0)
        self._draw_trail(trail)

    def end_replay(self) -> None:
        """Back to the live agent and trail."""
        with self.lock:
            hist = np.array(self.session.history)
        self.agent.position = (*self.session.state[:2], 0.0)
        self._draw_trail(hist)

    def plot(self, t: np.ndarray) -> None:
        """The speed plot, at the session's plot times `t`."""
        self._speed.append(float(np.hypot(*self.session.state[2:4])))
        self.speed_plot.data = (t, np.array(self._speed))

    def on_reset(self) -> None:
        self._speed = []
        self.agent.position = (*self.session.state[:2], 0.0)
        self._remove("/session/trail")
