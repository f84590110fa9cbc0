"""The maze view's goal controls: the Goal folder (presets, the spec text, one row per term) and the
Draw folder, and what clicks, rectangles and drags on the floor do to the term rows.

Every edit goes through `_edit_rows`, which rewrites the rows (playground/goal_rows.py), keeps the
widgets and the spec text in step with them and asks the session for a new plan.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import viser

from dog_core.errors import DogError
from dog_core.goals.goal import Goal, parse_term
from dog_core.goals.obstacles import with_avoid_terms
from dog_core.shapes import Box, Circle
from dog_core.worlds.maze.geodesic import reach_through_maze
from playground import goal_rows as gr
from playground.views.meshes import ray_floor_hit, screen_ray

START_PRESET = "to-destination"
"""The preset the page opens on (every maze layout has one: its farthest free cell, or (5, 5))."""


def card_names(rows: list[gr.TermRow]) -> list[str]:
    """Each row's card title: its kind, numbered where a kind repeats ("avoid 1", "avoid 2")."""
    kinds = [r.kind for r in rows]
    seen: dict[str, int] = {}
    names = []
    for kind in kinds:
        seen[kind] = seen.get(kind, 0) + 1
        names.append(f"{kind} {seen[kind]}" if kinds.count(kind) > 1 else kind)
    return names


class MazeGoalPanel:
    """The term rows and the controls that edit them (a base of `MazeView`, which sets `session`,
    `client`, `world`, `layout`, `dims` and `lock` before calling `__init__`)."""

    def __init__(self) -> None:
        w = self.world  # a preset's obstacles come as avoid rows with the world's margin and weight
        self.presets = {
            name: with_avoid_terms(s.goal, s.obstacles, w.obstacle_avoid, self.dims)
            for name, s in w.scenarios().items()
        }
        self.rows: list[gr.TermRow] = gr.rows_from_spec(self.presets[START_PRESET], self.dims)
        self.pending_box_corner: tuple[float, float] | None = None
        self._handles: dict[str, object] = {}
        self._dragged_at: dict[str, float] = {}
        self._syncing = False
        self._term_handles: list = []
        self._param_handles: list = []  # one text box per row: the term's parameters, editable
        self._remove_buttons: list = []
        self._cards: list = []
        self._cards_lock = threading.RLock()
        """One rebuild of the cards at a time: two callbacks (a click and a key) rebuilding at once
        entered the same viser folder from two threads, which viser refuses."""
        self.selected: int | None = None
        """Which obstacle (index among the enabled avoid rows) Delete removes: the one drawn or dragged last."""

    # -- the goal ------------------------------------------------------------------------------
    def goal(self) -> Goal:
        """The goal the planner gets: the rows' terms, each `reach` measured through the maze's
        corridors where it has inner walls (`dog_core.worlds.maze.geodesic`), as the CLI's agent does."""
        with self.lock:
            goal = gr.build_goal(self.rows, self.dims)
        return reach_through_maze(goal, self.layout)

    def goal_spec(self) -> str:
        with self.lock:
            return gr.spec_of(self.rows, self.dims)

    # -- GUI -----------------------------------------------------------------------------------
    def build_goal_controls(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Goal"):
            self.preset = gui.add_dropdown(
                "Preset",
                ["(custom)", *self.presets],
                initial_value=START_PRESET,
                hint="the goal of one of the paper's scenarios",
            )
            self.spec_text = gui.add_text(
                "Spec",
                initial_value=gr.spec_of(self.rows, self.dims),
                hint="the whole goal in the goal language (docs/goals.md); Enter applies",
            )
            self.terms_folder = gui.add_folder("Terms")
        with gui.add_folder("Draw"):
            self.mode = gui.add_dropdown(
                "Click sets",
                ["target", "circle", "box", "waypoint"],
                initial_value="target",
                hint="what a click on the floor adds (box: two clicks, or shift + drag)",
            )
            self.radius = gui.add_slider("Circle radius", 0.1, 1.5, 0.05, 0.5, hint="radius of the next circle (m)")
            self.solid = gui.add_checkbox(
                "Solid obstacles", True, hint="obstacles block the robot in the physics, not only in the goal"
            )
            self.drag = gui.add_checkbox("Drag handles", True, hint="drag the target and obstacles in the 3D view")
            clear = gui.add_button("Clear obstacles", hint="remove every obstacle")
            clear_path = gui.add_button("Clear waypoints", hint="remove the waypoint path")
        self._rebuild_term_rows()
        self.preset.on_update(lambda _: self._apply_preset())
        self.spec_text.on_update(lambda _: self._apply_spec_text())
        self.drag.on_update(lambda _: self._draw_handles())
        self.solid.on_update(lambda _: self.session.refresh())
        clear.on_click(lambda _: self._edit_rows(lambda rows: gr.without_kind(rows, "avoid")))
        clear_path.on_click(lambda _: self._edit_rows(lambda rows: gr.without_kind(rows, "follow")))
        self.client.scene.on_click()(self.on_scene_click)
        self.client.scene.on_rect_select(modifier="shift")(self.on_rect_select)

    def build_sampler_controls(self) -> None:
        pass

    def _rebuild_term_rows(self) -> None:
        """One compact card per term: a folder named by the term, holding its weight slider (the
        term's declared bounds), its parameter box, an on/off checkbox and a remove button."""
        with self._cards_lock:
            for h in self._cards:
                h.remove()
            self._cards, self._term_handles, self._param_handles, self._remove_buttons = [], [], [], []
            gui = self.client.gui
            names = card_names(self.rows)
            with self.terms_folder:
                for k, (row, name) in enumerate(zip(self.rows, names)):
                    term = parse_term(row.spec, self.dims)
                    lo, hi = term.weight_bounds
                    with gui.add_folder(name) as card:
                        weight = gui.add_slider(
                            "weight",
                            lo,
                            hi,
                            (hi - lo) / 100,
                            min(max(row.weight, lo), hi),
                            hint=f"this term's weight in the goal's energy ({lo:g} to {hi:g})",
                        )
                        params = gui.add_text(
                            "params",
                            initial_value=gr.params_of(row),
                            hint=f"{row.kind}'s parameters in the goal language (docs/goals.md); Enter applies",
                        )
                        enabled = gui.add_checkbox("on", row.enabled, hint="include this term in the goal")
                        remove = gui.add_button("remove", icon=viser.Icon.TRASH, color="gray", hint=f"delete {name}")
                    enabled.on_update(lambda ev, k=k: self._set_row(k, enabled=ev.target.value))
                    weight.on_update(lambda ev, k=k: self._set_row(k, weight=float(ev.target.value)))
                    params.on_update(lambda ev, k=k: self._set_params(k, ev.target.value))
                    remove.on_click(lambda _, k=k: self.remove_row(k))
                    self._cards.append(card)
                    self._term_handles += [enabled, weight]
                    self._param_handles.append(params)
                    self._remove_buttons.append(remove)

    def remove_selected(self) -> None:
        """Delete (the key): remove the selected obstacle, the one drawn or dragged last."""
        with self.lock:
            k, n = self.selected, len(gr.obstacles_of(self.rows, self.dims))
        if k is None or k >= n:
            self.client.add_notification(
                "Nothing selected", "draw or drag an obstacle first; Delete removes it.", auto_close_seconds=3.0
            )
            return
        self.selected = None
        self._edit_rows(lambda rows: gr.without_obstacle(rows, k))

    # -- editing the rows ----------------------------------------------------------------------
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
            self.session.show_error(error)
            self._param_handles[k].value = old
            return
        if self.solid.value and any(self.covers_agent(s) for s in gr.obstacles_of(edited, self.dims)):
            self.client.add_notification("Not changed", "that obstacle would cover the agent.", color="red")
            self._param_handles[k].value = gr.params_of(self.rows[k])
            return
        self._edit_rows(lambda _: edited)

    def _set_row(self, k: int, **changes) -> None:
        with self.lock:
            if k < len(self.rows):
                self.rows[k] = replace(self.rows[k], **changes)
        self._sync_spec_text()
        self.session.refresh()

    def _edit_rows(self, edit, rebuild: bool = True) -> None:
        """Apply `edit` to the rows. Where only numbers changed (a click moving the target, a drag)
        the row widgets stay and just relabel; `rebuild=False` skips even that (mid-drag)."""
        with self.lock:

            def shape(rows):
                return [(r.kind, r.weight, r.enabled) for r in rows]

            before, n_obstacles = shape(self.rows), len(gr.obstacles_of(self.rows, self.dims))
            self.rows = edit(self.rows)
            if len(gr.obstacles_of(self.rows, self.dims)) < n_obstacles:
                self.selected = None  # an obstacle went: the indices after it moved
            same_rows = shape(self.rows) == before and len(self._term_handles) == 2 * len(self.rows)
        self.preset.value = "(custom)"
        if rebuild and not same_rows:
            self._rebuild_term_rows()
        elif rebuild:
            for row, params in zip(self.rows, self._param_handles):
                if params.value != gr.params_of(row):
                    params.value = gr.params_of(row)
        self._sync_spec_text()
        self.session.refresh()

    def _with_drawn_obstacles(self, spec: str) -> list:
        """The rows of `spec` after the obstacles drawn now (the model is told they are avoided
        already, so its answer leaves them out)."""
        new = gr.rows_from_spec(spec, self.dims)
        with self.lock:
            drawn = [r for r in self.rows if r.kind == "avoid"]
        return drawn + [r for r in new if not (r.kind == "avoid" and any(r.spec == d.spec for d in drawn))]

    def check_goal_text(self, spec: str) -> None:
        """Refuse (DogError, sent back to the model) a spec whose obstacles, solid here, would cover
        the robot or its own target."""
        rows = self._with_drawn_obstacles(spec)
        if not self.solid.value:
            return
        shapes = gr.obstacles_of(rows, self.dims)
        for shape in shapes:
            if self.covers_agent(shape):
                x, y = (float(v) for v in self.session.state[:2])
                raise DogError(f"the obstacle {shape.to_spec()} would cover the robot at ({x:.2f}, {y:.2f})")
        self.world.check_goal(spec, tuple(shape.to_spec() for shape in shapes))

    def set_goal_spec(self, spec: str) -> None:
        """Replace the goal with `spec` (a checked spec: the "Describe the goal" box's answer),
        keeping the obstacles drawn."""
        rows = self._with_drawn_obstacles(spec)
        self._edit_rows(lambda _: rows)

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
            self.world.check_goal(gr.spec_of(rows, self.dims), ())  # terms that can never hold together
        except DogError as e:
            self.session.show_error(e)
            return
        self._edit_rows(lambda _: rows)

    _applying_preset = False

    def _apply_preset(self) -> None:
        """A preset sets its scenario's goal, nothing else: every goal runs with the same sampler."""
        name = self.preset.value
        if name in self.presets and not self._applying_preset:
            rows = gr.rows_from_spec(self.presets[name], self.dims)
            self._applying_preset = True
            try:
                self._edit_rows(lambda _: rows)  # (which marks the goal custom)
                self.preset.value = name
            finally:
                self._applying_preset = False

    # -- clicks and drags ----------------------------------------------------------------------
    def on_scene_click(self, event: viser.SceneClickEvent) -> None:
        hit = ray_floor_hit(event.ray_origin, event.ray_direction, z=0.0)
        if hit is None or not self.layout.is_free_point(hit[0], hit[1]):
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
                    self.session.show_error(e)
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
        bx0, by0, bx1, by1 = self.layout.bounds
        try:
            box = Box(
                round(max(min(xs), bx0), 3),
                round(max(min(ys), by0), 3),
                round(min(max(xs), bx1), 3),
                round(min(max(ys), by1), 3),
            )
        except DogError as e:
            self.session.show_error(e)
            return
        self._add_obstacle(box)

    def _add_obstacle(self, shape) -> None:
        if self.solid.value and self.covers_agent(shape):
            self.client.add_notification(
                "Not added", f"{shape.to_spec()} would cover the agent.", auto_close_seconds=4.0, color="red"
            )
            return
        with self.lock:
            self.selected = len(gr.obstacles_of(self.rows, self.dims))
        self._edit_rows(lambda rows: gr.with_obstacle(rows, shape, self.world.obstacle_avoid))

    def _on_drag(self, key: str, handle) -> None:
        """Move the target or obstacle `key` to where its gizmo is; refuse spots it cannot go."""
        self._dragged_at[key] = time.perf_counter()
        x, y = float(handle.position[0]), float(handle.position[1])
        if key == "target":
            if not self.layout.is_free_point(x, y):
                self.session.status.say(note="the target cannot go there (not on the free floor)")
                return
            self._edit_rows(lambda rows: gr.with_target(rows, x, y), rebuild=False)
            return
        k = int(key.removeprefix("obstacle"))
        self.selected = k
        with self.lock:
            moved = gr.with_obstacle_moved(self.rows, k, x, y)
            shape = gr.obstacles_of(moved, self.dims)[k]
        if self.solid.value and self.covers_agent(shape):
            self.session.status.say(note=f"{shape.to_spec()} would cover the agent")
            return
        self._edit_rows(lambda _: moved, rebuild=False)
