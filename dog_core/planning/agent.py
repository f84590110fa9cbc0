"""The closed-loop agent (the paper's Algorithm 1) over a batch of episodes run in lockstep.

One loop, as steps: `replan_due(t)`, `plan(states, t)` (one batched guided-sampling call for
every episode, warm-started from the last plans while the goal holds), `follow(plan, t)` and
`act(states, t)` (the plan state due, `lookahead` plan steps past the elapsed time, made into
an action by the executor). `run` composes them over an `EpisodeBatch` for the headless
commands and the benchmarks; each playground tab calls the same steps, planning on its worker
thread while its rollout thread acts. Goals that need the history get the executed states so
far. Recording is an observer (`RolloutObserver`) the loop calls; planning imports no recorder.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.goals.batch import GoalBatch
from dog_core.goals.goal import Goal
from dog_core.goals.obstacles import goal_with_avoid_terms
from dog_core.planning.episodes import EpisodeBatch
from dog_core.planning.guided import Plan, SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.waypoints import held_waypoints, position_velocity_pairs, with_path_velocities


@dataclass(frozen=True)
class AgentConfig:
    """How the agent replans and picks waypoints."""

    replan_every: int = 8
    """Env steps between replans."""
    lookahead: int = 0
    """Plan steps past the one due that the waypoint is taken from. 0: the next plan state,
    1..k env steps ahead, which is the range of Δ the executor was trained on (T_a = k)."""
    max_steps: int = 300
    warm_start: bool = True
    """Replan from the last plans shifted by the steps that passed, moved onto the agent and partly
    re-noised (`SamplerSettings.warm_fraction`), instead of from pure noise. A new goal always
    starts cold. It keeps the agent on the route it chose: cold replans every 12 steps flip
    between going round an obstacle one way or the other (zero-shot 77% -> 93-97% warm)."""
    path_velocity: float = 0.5
    """How much of each waypoint's velocity is the one the plan's positions imply rather than the
    plan's own velocity channels (0: the plan as sampled; see `dog_core.planning.waypoints`)."""
    held_dims: tuple[int, ...] = ()
    """State dims the executor is handed at the current state's value instead of the plan's (the
    hopper's vx; see `dog_core.planning.waypoints.held_waypoints`)."""
    obstacle_avoid: str | None = None
    """The parameters of the avoid term `run` adds to the goal for each solid obstacle an episode's
    env holds and the goal does not already avoid (the world's `obstacle_avoid`, e.g. the env's
    `reset(options={"obstacles": ...})`); None adds none."""
    retry_unfollowable: bool = False
    """Where none of an episode's plans can be followed (each torn, or through a region its goal
    excludes, such as a maze's walls), sample that episode's plans once more, cold, from other
    noise, and keep them if any of those can be: a second call only for the episodes stuck."""
    context: int = 0
    """Executed states, one plan step (stride env steps) apart, that each replan inpaints before
    the current one (`sample_plans(past=...)`), so that a plan continues the motion the body is
    in; an episode's first replans take the states it has. 0: the current state alone, as the
    paper's planner."""

    def __post_init__(self) -> None:
        for name, low in (("replan_every", 1), ("lookahead", 0), ("max_steps", 1), ("context", 0)):
            if getattr(self, name) < low:
                raise DogError(f"{name} must be >= {low}, got {getattr(self, name)}")
        if not 0.0 <= self.path_velocity <= 1.0:
            raise DogError(f"path_velocity must be in [0, 1], got {self.path_velocity}")
        if any(d < 0 for d in self.held_dims):
            raise DogError(f"held_dims are state dim indices >= 0, got {self.held_dims}")


@dataclass
class Rollout:
    """What a batch of episodes did: states [E, T+1, D] (NaN after an episode ends), and more."""

    states: np.ndarray
    actions: np.ndarray  # [E, T, A]
    done_step: np.ndarray  # [E] env steps taken (max_steps if never done)
    obstacle_contact: np.ndarray  # [E] any contact with an added obstacle
    plan_seconds: list[float] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)
    recording_error: str | None = None
    """Why the recording (if one was asked for) stopped early; the rollout itself is complete."""
    rewards: np.ndarray | None = None
    """[E, T] the env's reward per step (0 where the world has none, and after an episode ends)."""
    terminated: np.ndarray | None = None
    """[E] whether the world ended the episode (the hopper fell)."""


def shift_plans(
    plans: np.ndarray,
    plan_steps: float,
    pairs: tuple[tuple[int, int], ...],
    step_seconds: float,
) -> np.ndarray:
    """Plans [..., H, D] advanced by `plan_steps` (rounded): the states that passed are dropped and
    the end is extended at the last planned velocity of each (position, velocity) pair of dims
    (other dims held), `step_seconds` apart."""
    k = int(round(plan_steps))
    if k <= 0:
        return plans.copy()
    h = plans.shape[-2]
    k = min(k, h - 1)
    kept = plans[..., k:, :]
    last = plans[..., -1:, :]
    i = np.arange(1, k + 1, dtype=plans.dtype)[:, None]
    tail = np.repeat(last, k, axis=-2)
    for p, v in pairs:
        tail[..., p] = last[..., p] + i[:, 0] * last[..., v] * step_seconds
    return np.concatenate([kept, tail], axis=-2)


def anchor_plans(plans: np.ndarray, states: np.ndarray, pairs: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Translate each episode's plans [E, N, H, D] in their position dims so their first state is
    where the agent is now ([E, D]): the executed path drifts from the plan, and a warm start should
    not inherit the gap."""
    out = plans.copy()
    pos = [p for p, _ in pairs]
    offset = states[:, None, None, pos] - plans[:, :, :1, pos]
    out[..., pos] += offset
    out[..., 0, :] = states[:, None, :]
    return out


def past_states(history: np.ndarray, context: int, stride: int) -> np.ndarray | None:
    """Up to `context` executed states before the last of each episode's `history` [E, T, D], one
    plan step (`stride` env steps) apart, oldest first ([E, C, D]): as many as the episodes have
    lived through (None before the first plan step has passed); zeros where an episode has ended."""
    last = history.shape[1] - 1
    c = min(context, last // stride)
    if c == 0:
        return None
    return np.nan_to_num(history[:, last - stride * np.arange(c, 0, -1)]).astype(np.float32)


def fit_length(plans: np.ndarray, h: int) -> np.ndarray:
    """Plans [..., H', D] cut or extended (the last state held) to h states: a warm start for a
    replan that inpaints more past states than the last (`AgentConfig.context`) plans fewer."""
    if plans.shape[-2] >= h:
        return plans[..., :h, :]
    return np.concatenate([plans, np.repeat(plans[..., -1:, :], h - plans.shape[-2], axis=-2)], axis=-2)


def due_plan_step(elapsed: int, stride: int, horizon: int, lookahead: int = 0) -> int:
    """The index of the plan state an agent heads for `elapsed` env steps after the plan started:
    the next plan step not yet passed, `lookahead` plan steps further, capped at the plan's end."""
    return min(elapsed // stride + 1 + lookahead, horizon - 1)


def warm_start_plans(
    plans: np.ndarray, env_steps: int, stride: int, states: np.ndarray, pairs: tuple, step_seconds: float
) -> np.ndarray:
    """The last plans [E, N, H, D] made ready to warm-start the next replan: advanced by the
    `env_steps` that passed (plan steps of `stride` env steps) and moved onto `states` [E, D]."""
    shifted = shift_plans(plans, env_steps / stride, pairs, step_seconds)
    return anchor_plans(shifted, states, pairs)


class RolloutObserver(Protocol):
    """What the loop tells a recorder (`dog_core.recording.RerunRecorder` is one)."""

    @property
    def active(self) -> bool: ...

    def new_trail(self, episode: str) -> None: ...

    def log_step(
        self,
        episode: str,
        step: int,
        state: np.ndarray,
        action: np.ndarray | None,
        energies: Mapping[str, float] | None = None,
    ) -> None: ...

    def log_event(self, episode: str, step: int, text: str, level: str = "INFO") -> None: ...

    def log_replan(
        self,
        episode: str,
        step: int,
        plans: np.ndarray,
        energy: np.ndarray,
        chosen: int,
        goal_spec: str,
        settings: str,
        latency_ms: float,
    ) -> None: ...

    def end_episode(self, episode: str, step: int) -> None: ...

    def flush(self) -> None:
        """Make what was logged readable; a DogError if it cannot be written."""


def in_force_energies(plan: Plan, e: int) -> dict[str, float]:
    """Episode e's chosen plan's energies: the weighted total and each term."""
    c = int(plan.chosen[e])
    return {"total": float(plan.energy[e, c])} | {k: float(v[e, c]) for k, v in plan.terms.items()}


class Agent:
    """Plans with a guided diffusion planner and acts with an executor, for E episodes at once.

    Thread-safe for one planning thread beside one acting thread (a playground tab)."""

    def __init__(
        self,
        planner: DiffusionPlanner,
        executor,
        goal: Goal,
        settings: SamplerSettings,
        config: AgentConfig = AgentConfig(),
    ) -> None:
        self.planner, self.executor = planner, executor
        self.goal, self.settings, self.config = goal, settings, config
        if any(d >= planner.state_dim for d in config.held_dims):
            raise DogError(f"held_dims {config.held_dims} name dims past the planner's {planner.state_dim}")
        if config.context > planner.horizon - 2:
            raise DogError(
                f"context {config.context}: the planner's plans hold {planner.horizon} states, so at most {planner.horizon - 2}"
            )
        self.pairs = position_velocity_pairs(planner)
        self._lock = threading.Lock()
        self._goal_version = 0
        self._planned_version = -1
        self.last_plan: Plan | None = None
        self._followed: tuple[np.ndarray, int] | None = None  # chosen plans [E, H, D], env step planned at
        self.sampler: Callable[..., Plan] = sample_plans
        """What `plan` samples with: `sample_plans`, or a shared `PlanBatcher.sample` that gathers
        the replans of several agents (playground tabs) into one network call."""

    # -- the steps ---------------------------------------------------------------------------
    def set_goal(self, goal: Goal) -> None:
        """Accept a new goal; the next replan is due at once and starts cold."""
        with self._lock:
            self.goal = goal
            self._goal_version += 1

    def reset(self) -> None:
        """Forget the followed plan and the warm-start plans (a new episode: the next step replans cold)."""
        with self._lock:
            self.last_plan, self._followed, self._planned_version = None, None, -1

    @property
    def goal_version(self) -> int:
        """Counts `set_goal` calls: a plan made for an older version is followed, but replans soon."""
        return self._goal_version

    @property
    def following(self) -> bool:
        return self._followed is not None

    def replan_due(self, t: int) -> bool:
        """Whether env step t needs a new plan: none yet, a new goal, or `replan_every` steps since."""
        with self._lock:
            if self._followed is None or self._planned_version != self._goal_version:
                return True
            return t - self._followed[1] >= self.config.replan_every

    def plan(
        self,
        states: np.ndarray,
        t: int,
        history: np.ndarray | None = None,
        seed: int | None = 0,
        warm: bool | None = None,
    ) -> Plan:
        """One guided sample from every episode's state [E, D] at env step t (not yet followed).
        Warm-started from the last plans when `warm` (default: the config's) and the goal and the
        sample count have not changed since them."""
        with self._lock:
            goal, settings, version, last = self.goal, self.settings, self._goal_version, self.last_plan
            planned_at = self._followed[1] if self._followed is not None else None
            same = self._planned_version == version
        warm = self.config.warm_start if warm is None else warm
        past = self._past(states, history)
        init = None
        if warm and same and last is not None and planned_at is not None:
            if last.plans.shape[:2] == (len(states), settings.samples):
                init = warm_start_plans(last.plans, t - planned_at, self.planner.stride, states, *self.pairs)
                init = fit_length(init, self.planner.horizon - (0 if past is None else past.shape[1]))
        hist = torch.from_numpy(np.nan_to_num(history)) if goal.needs_history and history is not None else None
        # Handed only when there is one: a sampler without the option still serves agents without a past.
        with_past = {} if past is None else {"past": past}
        plan = self.sampler(self.planner, goal, states, settings, seed=seed, history=hist, init=init, **with_past)
        if self.config.retry_unfollowable and plan.followable is not None:
            self._retry_stuck(plan, goal, states, settings, seed, hist, past)
        plan.goal_version = version
        return plan

    def _past(self, states: np.ndarray, history: np.ndarray | None) -> np.ndarray | None:
        """The executed states each replan inpaints before the current one (`AgentConfig.context`)."""
        if self.config.context == 0 or history is None:
            return None
        hist = np.asarray(history, np.float32)
        return past_states(hist[None] if hist.ndim == 2 else hist, self.config.context, self.planner.stride)

    def _retry_stuck(self, plan: Plan, goal, states: np.ndarray, settings, seed: int | None, hist, past) -> None:
        """`retry_unfollowable`: the episodes with no followable plan sampled again (in place)."""
        stuck = np.flatnonzero(~plan.followable.any(axis=1))
        if len(stuck) == 0:
            return
        sub_goal = GoalBatch([goal.goals[e] for e in stuck]) if isinstance(goal, GoalBatch) else goal
        sub_hist = hist[torch.from_numpy(stuck)] if hist is not None and hist.dim() == 3 else hist
        sub_past = {} if past is None else {"past": past[stuck]}
        again_seed = None if seed is None else seed + 1_000_003
        again = self.sampler(
            self.planner, sub_goal, states[stuck], settings, seed=again_seed, history=sub_hist, **sub_past
        )
        better = again.followable.any(axis=1)
        for k, e in enumerate(stuck):
            if not better[k]:
                continue
            plan.plans[e], plan.energy[e], plan.valid[e] = again.plans[k], again.energy[k], again.valid[k]
            plan.followable[e], plan.chosen[e] = again.followable[k], again.chosen[k]
            for name, values in plan.terms.items():
                if name in again.terms:
                    values[e] = again.terms[name][k]
        plan.seconds += again.seconds

    def follow(self, plan: Plan, t: int) -> None:
        """From env step t on, head along each episode's chosen plan (velocities blended with the path's)."""
        chosen = with_path_velocities(plan.best(), *self.pairs, self.config.path_velocity)
        with self._lock:
            self.last_plan, self._followed = plan, (chosen, t)
            self._planned_version = plan.goal_version if plan.goal_version >= 0 else self._goal_version

    def act(self, states: np.ndarray, t: int) -> np.ndarray:
        """Every episode's action [E, A] at env step t towards its due waypoint."""
        with self._lock:
            if self._followed is None:
                raise DogError("no plan to follow yet: plan and follow one first")
            chosen, planned_at = self._followed
        due = due_plan_step(t - planned_at, self.planner.stride, chosen.shape[1], self.config.lookahead)
        waypoint = held_waypoints(chosen[:, due], states, self.config.held_dims)
        act = self.executor.act(torch.from_numpy(states), torch.from_numpy(waypoint.astype(np.float32)))
        return act.numpy().astype(np.float64)

    # -- the headless loop -------------------------------------------------------------------
    def run(
        self,
        batch: EpisodeBatch,
        seed: int = 0,
        done_fn: Callable[[np.ndarray], np.ndarray] | None = None,
        keep_plans: bool = False,
        observer: RolloutObserver | None = None,
        episode_names: list[str] | None = None,
    ) -> Rollout:
        """Run every episode of `batch` until `done_fn(states [E, D]) -> bool [E]`, the world ends
        it (a fall), or max_steps.

        With an `observer` (a recorder), every env step and replan of episode e is logged under
        `episode_names[e]` (default `episode_000`...), and the file is flushed at the end.
        """
        self.reset()  # a run is new episodes: nothing from an earlier run is followed or warm-started
        own_goal = self.goal
        if self.config.obstacle_avoid is not None:
            dims = self.planner.state_dims
            self.goal = goal_with_avoid_terms(own_goal, batch.solid_obstacles(), self.config.obstacle_avoid, dims)
        self.goal = batch.ground_goal(self.goal)
        try:
            return self._run(batch, seed, done_fn, keep_plans, observer, episode_names)
        finally:
            self.goal = own_goal

    def _run(self, batch, seed, done_fn, keep_plans, observer, episode_names) -> Rollout:
        n_ep, cfg = batch.n, self.config
        dim = self.planner.state_dim
        states = np.full((n_ep, cfg.max_steps + 1, dim), np.nan, dtype=np.float32)
        actions = np.full((n_ep, cfg.max_steps, batch.action_dim), np.nan, dtype=np.float32)
        alive = np.ones(n_ep, dtype=bool)
        done_step = np.full(n_ep, cfg.max_steps)
        contact = np.zeros(n_ep, dtype=bool)
        rollout = Rollout(states, actions, done_step, contact)
        rollout.rewards = np.zeros((n_ep, cfg.max_steps), dtype=np.float64)
        rollout.terminated = np.zeros(n_ep, dtype=bool)

        states[:, 0] = batch.observe()
        names = episode_names or [f"episode_{e:03d}" for e in range(n_ep)]
        if len(names) != n_ep:
            batch.close()
            raise DogError(f"{len(names)} episode names for {n_ep} episodes")
        log = observer if observer is not None and observer.active else None
        in_force: list[dict[str, float]] = [{} for _ in range(n_ep)]
        if log is not None:
            for e in range(n_ep):
                log.new_trail(names[e])
                log.log_step(names[e], 0, states[e, 0], None)
        try:
            for t in range(cfg.max_steps):
                now = batch.observe()
                if done_fn is not None:
                    finished = alive & done_fn(now)
                    done_step[finished] = t
                    alive &= ~finished
                    if log is not None:
                        for e in np.nonzero(finished)[0]:
                            log.log_event(names[e], t, f"goal reached after {t} env steps")
                if not alive.any():
                    break
                if self.replan_due(t):
                    new_goal = self._planned_version != self._goal_version
                    plan = self.plan(now, t, history=states[:, : t + 1], seed=seed + t)
                    rollout.plan_seconds.append(plan.seconds)
                    if keep_plans:
                        rollout.plans.append(plan)
                    if log is not None:
                        self._log_replan(log, names, alive, t, plan, in_force, new_goal)
                    self.follow(plan, t)
                act = self.act(now, t)
                for e in np.nonzero(alive)[0]:
                    reward, terminated = batch.step(e, act[e])
                    rollout.rewards[e, t] = reward
                    contact[e] |= batch.touched_obstacle(e)
                    if terminated:
                        rollout.terminated[e] = True
                        done_step[e] = t + 1
                after = batch.observe()
                actions[alive, t] = act[alive]
                states[alive, t + 1] = after[alive]
                if log is not None:
                    for e in np.nonzero(alive)[0]:
                        log.log_step(names[e], t + 1, states[e, t + 1], act[e], in_force[e])
                alive &= ~rollout.terminated
        finally:
            batch.close()
            if log is not None:
                for e in range(n_ep):
                    log.end_episode(names[e], int(np.isfinite(states[e, :, 0]).sum()) - 1)
                try:
                    log.flush()
                except DogError as err:
                    rollout.recording_error = str(err)
        return rollout

    def _log_replan(self, log: RolloutObserver, names, alive, t: int, plan: Plan, in_force: list, new_goal: bool):
        """Log episode e's plans, and remember the chosen plan's energies for its step logs."""
        spec, settings = self.goal.to_spec(), self.settings.describe()
        for e in np.nonzero(alive)[0]:
            if new_goal:
                log.log_event(names[e], t, f"goal: {spec or '(none)'}")
            c = int(plan.chosen[e])
            log.log_replan(names[e], t, plan.plans[e], plan.energy[e], c, spec, settings, plan.seconds * 1000)
            in_force[e] = in_force_energies(plan, e)
