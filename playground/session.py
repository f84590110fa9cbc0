"""One browser tab's session, for any world: the Sampler and Run panels, planning, the rollout, recording.

The closed loop is `dog_core.planning.agent.Agent`, one per session: the session's `LatestWins`
worker calls `agent.plan` then `agent.follow` (so the viser callback threads never block and a
newer request supersedes a pending one), and the rollout thread calls `agent.act` and steps a
1-episode batch of the world at up to real time (one env step per env dt). When the agent says a
replan is due, the rollout waits for it (lockstep, as `evaluate`'s loop): the robot never runs on a
plan older than its replan interval, it slows down instead and the status line says so.
Everything that differs between worlds (the goal controls, what is drawn, why a rollout stops)
is the session's view (playground/views), chosen by `world.draw.view`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import replace

import numpy as np
import torch
import viser

from dog_core.errors import DogError
from dog_core.goals import Goal
from dog_core.planning.agent import Agent, in_force_energies
from dog_core.planning.guided import Plan, SamplerSettings, sample_plans
from playground.denoising import DenoisingPanel
from playground.goal_text import GoalTextPanel
from playground.keys import Keyboard
from playground.latest_wins import LatestWins
from playground.lockstep import Lockstep
from playground.replay import ReplayPanel
from playground.rollout_controls import SECONDS_X, RolloutControls
from playground.sampler_panel import SamplerPanel
from playground.session_recording import SessionRecording
from playground.status_line import StatusLine

RTF_EVERY = 10
"""Env steps between updates of the status line while running."""
FRAME_S = 1 / 30
"""While running, the robot is redrawn at most this often (wall seconds): every scene update costs
the page a redraw, and a page rendered without a GPU took a core drawing the hopper every 2 steps."""
PLAN_FRAME_S = 0.1
"""While running, a new plan is drawn at most this often (each is still followed and recorded)."""
PLOT_FRAME_S = 0.25
"""While running, the live plots are updated at most this often."""
PLOT_COLORS = ["purple", "red", "orange", "green", "blue", "brown", "magenta", "olive"]


class Session(SamplerPanel, RolloutControls, Lockstep, DenoisingPanel, ReplayPanel, GoalTextPanel):
    """Everything one client sees and does; `view` holds what is particular to the world."""

    def __init__(self, client: viser.ClientHandle, shared, scenes: tuple[str, ...] = (), on_switch=None) -> None:
        """`scenes`: what the tab's Scene dropdown offers; `on_switch(session, scene)` switches it."""
        from playground.views import view_for

        self.client, self.shared = client, shared
        self._ready = threading.Event()
        """Set once the session is built: a click or a button the page sends before that (a fast
        user, a script) is applied when it is, not lost to a half-built session."""
        self.scenes, self._on_switch = tuple(scenes), on_switch
        self.world = shared.world
        self.dims = self.world.scene.state_dims
        self.dt = float(self.world.scene.dt)
        self.lock = threading.RLock()
        self.closed = False
        self.start = self.world.start_state(None).astype(np.float32)
        self.state = self.start.copy()
        self.history: list[np.ndarray] = [self.state.copy()]
        self.env_step, self.sim_time = 0, 0.0
        self.last_latency_ms: float | None = None
        self.errors_shown = 0
        self.replan_ms: deque[float] = deque(maxlen=10_000)
        """Each replan's latency as this tab saw it (ms): the wait for the shared model included."""
        self._drawn_at = {"state": -1e9, "plan": -1e9, "plot": -1e9}
        """When the robot, the plan and the plots were last drawn (the throttles while running)."""
        self._undrawn_plan = False
        self._in_force: dict[str, float] = {}
        self._series: dict[str, list[float]] = {"t": []}
        self._logged_spec: str | None = None
        self._logged_obstacles: list = []
        self._seeds = np.random.default_rng()
        self._plan_line = "no plan yet"
        self._init_lockstep()
        self.worker = LatestWins(f"plan-{client.client_id}", on_error=self.show_error)
        self.recording = SessionRecording(
            client.client_id,
            shared.make_recorder,
            shared.recorder,
            shared.rollouts_dir,
            shared.recordings_dir,
            on_error=self._recording_error,
        )
        self.view = view_for(self.world)(self)
        self._build_gui()
        self.agent = self._new_agent()
        self._new_batch(None)
        self.view.draw_static()
        self._ready.set()
        self.refresh()

    # -- GUI ---------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, view = self.client.gui, self.view
        self.keyboard = Keyboard(
            self.client,
            {
                "run_pause": lambda: self._when_ready(self.run_or_pause),
                "step": lambda: self._when_ready(self.step_once),
                "reset": lambda: self._when_ready(self.reset),
                "remove": lambda: self._when_ready(self.remove_selected),
                "help": self.keyboard_help,
            },
        )
        if self.scenes:
            here = self.world.scene.name
            self.scene_choice = gui.add_dropdown(
                "Scene",
                self.scenes if here in self.scenes else (here, *self.scenes),
                initial_value=here,
                hint="every world with a shipped model; switching keeps the sampler settings you changed",
            )
            self.scene_choice.on_update(lambda _: self._switch_scene())
        view.build_goal_controls()
        self._build_goal_text_panel()
        self._build_sampler_panel()
        with gui.add_folder("Run") as self.run_folder:
            self.run_button = gui.add_button("Run", icon=viser.Icon.PLAYER_PLAY, hint="run the robot in MuJoCo (space)")
            self.pause_button = gui.add_button(
                "Pause", icon=viser.Icon.PLAYER_PAUSE, disabled=True, hint="pause the robot (space)"
            )
            step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="one env step while paused (s)")
            reset = gui.add_button("Reset", icon=viser.Icon.REFRESH, hint="back to the start state (r)")
            self.record = gui.add_checkbox("Record session", False, hint="record to a new .rrd; download it on stop")
            self.status = StatusLine(gui.add_markdown(""))
            view.build_run_controls()
            self.energy_plot = self._make_energy_plot(["total"])
        with gui.add_folder("Display"):
            self.overlay = gui.add_checkbox(
                "Unguided overlay",
                False,
                hint="also sample the fan from the same noise without the goal, in grey (costs a second sample)",
            )
            self.legend = gui.add_markdown("")
        self._build_denoising_panel()
        self._build_replay_panel()
        self.overlay.on_update(lambda _: self._toggle_overlay())
        self.run_button.on_click(lambda _: self._when_ready(self.run))
        self.pause_button.on_click(lambda _: self._when_ready(self.pause))
        step.on_click(lambda _: self._when_ready(self.step_once))
        reset.on_click(lambda _: self._when_ready(self.reset))
        self.record.on_update(lambda _: self._toggle_recording())

    def _when_ready(self, action) -> None:
        """`action()` once the session is built (at once, nearly always)."""
        if self._ready.wait(timeout=30) and not self.closed:
            action()

    def _switch_scene(self) -> None:
        """The Scene dropdown changed: the server swaps this tab's session (on a thread: the new
        world's model may have to load first)."""
        name = self.scene_choice.value
        if name != self.world.scene.name and self._on_switch is not None and not self.closed:
            threading.Thread(target=self._on_switch, args=(self, name), daemon=True).start()

    # -- keys ----------------------------------------------------------------------------------
    def run_or_pause(self) -> None:
        self.pause() if self.running else self.run()

    def remove_selected(self) -> None:
        """Delete: the view removes its selected obstacle, if it has obstacles and one is selected."""
        remove = getattr(self.view, "remove_selected", None)
        if remove is None:
            self.client.add_notification("Nothing to remove", "this world has no obstacles.", auto_close_seconds=3.0)
        else:
            remove()

    def keyboard_help(self) -> None:
        self.keyboard.show_help(getattr(self.view, "help_lines", ()))

    def rollout_changed(self) -> None:
        """Run started or the rollout ended: Run and Pause enabled for what can be done now (nothing
        once the tab is closed: its scene handles are gone)."""
        if self.closed:
            return
        if self.running:
            self._restart_timing()
        self.run_button.disabled, self.pause_button.disabled = self.running, not self.running
        with self.lock:
            step, t = self.env_step, self.sim_time
        if self.running:
            self.status.say(robot=f"running from step {step}")
        else:
            self.status.say(robot=f"{self._stop_reason} at step {step} ({t:.2f} s)")
            self.view.draw_state(False)  # where it stopped (the frame-rate throttle may have skipped it)
            if self._undrawn_plan and not self.worker.busy and not self.closed:
                self.worker.submit(self._draw_followed_plan)  # the plan in force, skipped by the throttle

    def _draw_followed_plan(self) -> None:
        plan = self.last_plan
        if plan is not None and self._undrawn_plan and not self.closed:
            self._undrawn_plan = False
            self._show_plan(plan, self.view.anchor())

    def _new_agent(self) -> Agent:
        agent = Agent(self.shared.planner, self._actor(), self.view.goal(), self.settings(), self.agent_config())
        agent.sampler = self.shared.sampler  # the server's: tabs replanning together share a network call
        return agent

    def _new_batch(self, state: np.ndarray | None) -> None:
        """A 1-episode batch with the solid obstacles in force: from the start, or from `state`."""
        obstacles = self.view.obstacles()
        try:
            batch = self.view.episodes(state, obstacles)
        except DogError as e:  # e.g. an obstacle over the start the agent is reset to
            if not obstacles:
                raise
            self.show_error(DogError(f"{e}; the obstacles are not solid until that changes"))
            batch = self.view.episodes(state, [])
        with self.lock:
            self.batch, self._batch_obstacles = batch, obstacles
            self.state = batch.observe()[0].copy()

    @property
    def last_plan(self) -> Plan | None:
        """The plan the agent follows (a preview is drawn, never followed)."""
        return self.agent.last_plan

    def goal_spec(self) -> str:
        return self.view.goal_spec()

    # -- planning ------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Redraw the goal now and request a new plan in the background (latest wins). Before the
        session is built it does nothing (the build ends with a refresh of whatever was edited), nor
        after the tab closed."""
        if not self._ready.is_set() or self.closed:
            return
        self._log_goal_changes()
        self.view.draw_goal()
        self.status.say(planner="planning...")
        self.request_plan()

    def request_plan(self) -> None:
        self.worker.submit(self._plan_job)

    def _plan_job(self) -> None:
        """Plan from the current state; the agent follows it from the step it was planned at."""
        try:
            self._plan_and_show()
        finally:
            with self._planned:  # a rollout waiting for this plan (or for the worker) looks again
                self._planned.notify_all()

    def _plan_and_show(self) -> None:
        with self.lock:
            goal, agent = self.view.goal(), self.agent
            state, step, anchor = self.state.copy(), self.env_step, self.view.anchor()
            wants_history = goal.needs_history or agent.config.context > 0  # the agent's past (`AgentConfig.context`)
            history = np.array(self.history, dtype=np.float32)[None] if wants_history else None
        if goal.to_spec() != agent.goal.to_spec():
            agent.set_goal(goal)  # the next plan starts cold
        settings = agent.settings = self.settings()
        last = agent.last_plan
        same_goal = last is not None and last.goal_version == agent.goal_version
        if self._preview(goal, state, history, anchor, skip=self.running and same_goal) and self.worker.has_pending:
            return  # a newer request supersedes this one; its own plan follows
        warm = self.running and agent.config.warm_start
        seed = int(self._seeds.integers(2**31))  # kept, so the unguided overlay can start from the same noise
        asked = time.perf_counter()
        plan = agent.plan(state[None], step, history=history, seed=seed, warm=warm)  # shared.sampler locks
        self.replan_ms.append((time.perf_counter() - asked) * 1000)  # with any wait for the shared model
        with self.lock:
            if self.agent is not agent:  # Reset while it was planning: the plan is for a finished episode
                return
        agent.follow(plan, step)
        with self._planned:
            self._planned.notify_all()
        if self.running:
            self._replay_plan(step, plan, anchor)
        with self.lock:
            self.last_latency_ms = plan.seconds * 1000
            self._in_force = in_force_energies(plan, 0)
        self.recording.replan(step, plan, goal.to_spec(), settings.describe())
        if self.running and time.perf_counter() - self._drawn_at["plan"] < PLAN_FRAME_S:
            self._undrawn_plan = True  # followed, not drawn: the page keeps up (drawn when the run stops)
            return
        self._drawn_at["plan"], self._undrawn_plan = time.perf_counter(), False
        if not self.closed:  # a plan that finishes after its tab closed has no page to go to
            self._show_plan(plan, anchor)
            if self.overlay.value and not self.worker.has_pending:
                self._draw_unguided(state, settings, seed, anchor, plan)
            if self.watching and not self.worker.has_pending:
                self._record_denoising(state, settings, seed, history, anchor)

    def _draw_unguided(self, state: np.ndarray, settings: SamplerSettings, seed: int, anchor, plan: Plan) -> None:
        """The fan the same noise gives without the goal (scale 0, same seed, samples and steps),
        so the page can show what the goal changed. Cold: a warm-started plan began from the last
        plans, which the unguided fan does not have."""
        self.status.say(planner=f"{self._plan_line}; sampling the unguided overlay...")
        with self.shared.plan_lock:
            unguided = sample_plans(self.shared.planner, Goal([]), state[None], replace(settings, scale=0.0), seed=seed)
        if not self.closed and self.overlay.value:
            self.view.draw_unguided(unguided, anchor)
            self._show_plan(plan, anchor, redraw=False)

    def _toggle_overlay(self) -> None:
        if self.overlay.value:
            self.refresh()  # a replan draws the overlay beside it
        else:
            self.view.draw_unguided(None, None)
            if self.last_plan is not None:
                self._show_plan(self.last_plan, self.view.anchor(), redraw=False)

    def _preview(self, goal, state: np.ndarray, history, anchor, skip: bool) -> bool:
        """Draw the view's cheap `preview` distribution first when the panel's own settings are slow
        (gradient through the model) and someone waits: any request while paused, a changed goal
        while running. Returns whether it drew one. It is neither followed nor recorded."""
        settings, quick = self.settings(), self.view.preview
        if skip or quick is None or not settings.through_model or settings.scale == 0 or not goal.terms:
            return False
        quick = replace(quick, samples=settings.samples, grad_norm=settings.grad_norm, clip=settings.clip)
        hist = torch.from_numpy(history) if history is not None else None
        self.status.say(planner="planning: a quick preview first...")
        with self.shared.plan_lock:
            plan = sample_plans(self.shared.planner, goal, state[None], quick, seed=0, history=hist)
        if not self.closed:
            steps = f"{quick.steps} steps on {'the model' if quick.through_model else 'x0_hat'}"
            self._show_plan(plan, anchor, f"preview: {plan.seconds * 1000:.0f} ms ({steps}), refining...")
        return True

    def _show_plan(self, plan: Plan, anchor, status: str | None = None, redraw: bool = True) -> None:
        """Draw a plan (`redraw=False`: only its legend and status) and say what the planner did."""
        line = self.view.draw_plan(plan, anchor) if redraw else self._plan_line
        if status is None:
            self._plan_line = line
        self.legend.content = self.view.legend(plan, self.overlay.value)
        self.status.say(
            planner=status or f"{line}; idle until the next change" + (" or replan" if self.running else "")
        )

    def show_error(self, e: BaseException) -> None:
        msg = str(e) if isinstance(e, DogError) else f"{type(e).__name__}: {e}"
        self.errors_shown += 1
        self.client.add_notification("Error", msg, auto_close_seconds=6.0, color="red")
        self.status.say(planner=f"error: {msg}")
        self.recording.event(self.env_step, f"error shown: {msg}", level="ERROR")

    # -- recording -----------------------------------------------------------------------------
    def _recording_error(self, msg: str) -> None:
        """A recorder failed: say so once; the session goes on without that file."""
        self.client.add_notification("Recording stopped", msg, auto_close_seconds=8.0, color="yellow")
        if self.recording.toggled is None and self.record.value:
            self.record.value = False

    def _log_goal_changes(self) -> None:
        with self.lock:
            spec, obstacles = self.view.goal_spec(), self.view.obstacles()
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
            return self.view.goal_spec(), self.view.obstacles()

    def _reset_world(self) -> None:
        self.end_replay()
        with self.lock:
            self._series = {"t": []}
            self.agent = self._new_agent()  # nothing followed yet; the next plan starts cold
        self._new_batch(None)
        with self.lock:  # the step goes back with the state, so that step 0 is never read with an old state
            self.env_step, self.sim_time = 0, 0.0
            self.history = [self.state.copy()]
        self.view.on_reset()
        self._logged_spec, self._logged_obstacles = None, []
        self.status.say(robot="at the start (step 0)")

    def step_once(self) -> None:
        if not self.running:
            self._advance(live=lambda: not self.closed)
            self.status.say(robot=f"paused at step {self.env_step} ({self.sim_time:.2f} s)")

    def _step_rollout(self) -> str | None:
        stop = self._advance()
        if self.env_step % RTF_EVERY == 0:
            self._say_running()
        if stop is None:
            return None
        reason, color = stop
        self.client.add_notification(
            reason.capitalize(), f"in {self.sim_time:.2f} s of simulated time", auto_close_seconds=5.0, color=color
        )
        self.recording.event(self.env_step, f"{reason} in {self.sim_time:.2f} s")
        return reason

    def _advance(self, live=None) -> tuple[str, str] | None:
        """One env step of the closed loop; returns why the rollout stops here, if it does.
        `live()` says whether to keep waiting for a due plan (default: while running)."""
        with self.lock:
            obstacles = self.view.obstacles()
            rebuild = obstacles != self._batch_obstacles
            state = self.state.copy()
        if rebuild:  # solid obstacles changed: the same state in a world with the new ones
            self._new_batch(state)
        agent, t = self.agent, self.env_step
        if agent.replan_due(t) and not self._await_plan(agent, t, live or (lambda: self.running)):
            return None  # paused, reset or closed while it waited: this step is not taken
        act = agent.act(state[None], t)[0]
        _, terminated = self.batch.step(0, act)
        with self.lock:
            self.env_step += 1
            self.state = self.batch.observe()[0].copy()
            self.history.append(self.state.copy())
            self.sim_time += self.dt
            energies = dict(self._in_force)
        self.recording.step(self.env_step, self.state, act, energies)
        self._replay_step()
        now = time.perf_counter()
        if terminated or not self.running or now - self._drawn_at["state"] >= FRAME_S:
            self._drawn_at["state"] = now
            self.view.draw_state(terminated)
        if self.env_step % self.view.plot_every == 0 and now - self._drawn_at["plot"] >= PLOT_FRAME_S:
            self._drawn_at["plot"] = now
            self._plot(energies)
        return self.view.stop(terminated) or self._arrived(agent)

    def _arrived(self, agent: Agent) -> tuple[str, str] | None:
        """The goal's own arrival test (`Goal.arrival`), as `evaluate` ends an episode: every
        terminal term has held since the goal was set (a new goal or a reset starts it afresh)."""
        if not self.world.scene.ends_on_arrival:  # the world's goals are states to reach and hold
            return None
        key = (id(agent), agent.goal_version)
        if getattr(self, "_arrival_key", None) != key:
            self._arrival_key, self._arrival = key, agent.goal.arrival()
        if self._arrival is not None and bool(self._arrival(self.state[None])[0]):
            return "target reached", "green"
        return None

    # -- plots ---------------------------------------------------------------------------------
    def _make_energy_plot(self, terms: list[str]):
        """The chosen plan's energy over time: the weighted total and each term (unweighted)."""
        series = [viser.uplot.Series(label="t (s)")] + [
            viser.uplot.Series(label=name, stroke=PLOT_COLORS[k % len(PLOT_COLORS)], width=2 if k == 0 else 1)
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

    def _plot(self, energies: dict[str, float]) -> None:
        energies = energies or {"total": 0.0}
        s = self._series
        s["t"].append(self.sim_time)
        terms = ["total", *sorted(k for k in energies if k != "total")]
        for name in terms:  # a term missing for a while (or joining later) leaves NaN gaps
            col = s.setdefault(f"e:{name}", [])
            col.extend([float("nan")] * (len(s["t"]) - 1 - len(col)))
            col.append(energies.get(name, float("nan")))
        if terms != self._plotted_terms:
            self.energy_plot.remove()
            with self.run_folder:
                self.energy_plot = self._make_energy_plot(terms)
        t = np.array(s["t"])
        self.energy_plot.data = (t, *(np.array(s[f"e:{n}"]) for n in terms))
        self.view.plot(t)

    def close(self) -> None:
        self.closed = True
        self.stop_rollout("tab closed")
        self.worker.stop()
        self.recording.close(self.env_step)
