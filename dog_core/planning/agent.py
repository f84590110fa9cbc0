"""The closed-loop agent (the paper's Algorithm 1) over a batch of episodes run in lockstep.

Every `replan_every` env steps (and at once after `set_goal`) one batched guided-sampling call
plans for all live episodes; between replans each episode heads for the plan state due
(`lookahead` plan steps past the elapsed time) through the executor or the PD controller;
MuJoCo steps every episode. Goals that need the history get the executed states so far.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from dog_core.envs.episodes import EpisodeBatch, MazeEpisodes
from dog_core.envs.point_maze import PointMazeEnv
from dog_core.errors import DogError
from dog_core.goals.goal import Goal
from dog_core.planning.guided import Plan, SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.waypoints import held_waypoints, position_velocity_pairs, with_path_velocities
from dog_core.recording import RecordingError, RerunRecorder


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

    def __post_init__(self) -> None:
        if self.replan_every < 1 or self.lookahead < 0 or self.max_steps < 1:
            raise DogError(f"need replan_every >= 1, lookahead >= 0, max_steps >= 1: {self}")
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
    pairs: tuple[tuple[int, int], ...] = ((0, 2), (1, 3)),
    step_seconds: float = 0.02,
) -> np.ndarray:
    """Plans [..., H, D] advanced by `plan_steps` (rounded): the states that passed are dropped and
    the end is extended at the last planned velocity of each (position, velocity) pair (other
    dims held). The defaults are the maze's (x, vx), (y, vy) at stride 2."""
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


def anchor_plans(
    plans: np.ndarray, states: np.ndarray, pairs: tuple[tuple[int, int], ...] = ((0, 2), (1, 3))
) -> np.ndarray:
    """Translate each episode's plans [E, N, H, D] in their position dims so their first state is
    where the agent is now ([E, D]): the executed path drifts from the plan, and a warm start should
    not inherit the gap."""
    out = plans.copy()
    pos = [p for p, _ in pairs]
    offset = states[:, None, None, pos] - plans[:, :, :1, pos]
    out[..., pos] += offset
    out[..., 0, :] = states[:, None, :]
    return out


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


class Agent:
    """Plans with a guided diffusion planner and acts with an executor, for E episodes at once."""

    def __init__(
        self,
        planner: DiffusionPlanner,
        executor,
        env: PointMazeEnv | None,
        goal: Goal,
        settings: SamplerSettings,
        config: AgentConfig = AgentConfig(),
    ) -> None:
        self.planner, self.executor, self.env = planner, executor, env
        self.goal, self.settings, self.config = goal, settings, config
        if any(d >= planner.state_dim for d in config.held_dims):
            raise DogError(f"held_dims {config.held_dims} name dims past the planner's {planner.state_dim}")
        self._goal_changed = True

    def set_goal(self, goal: Goal) -> None:
        """Accept a new goal; the next step replans with it."""
        self.goal = goal
        self._goal_changed = True

    def run(
        self,
        starts: np.ndarray | EpisodeBatch,
        seed: int = 0,
        done_fn: Callable[[np.ndarray], np.ndarray] | None = None,
        keep_plans: bool = False,
        recorder: RerunRecorder | None = None,
        episode_names: list[str] | None = None,
    ) -> Rollout:
        """Run episodes until `done_fn(states [E, D]) -> bool [E]`, the world ends them (a fall),
        or max_steps. `starts`: maze starts [E, 2 or 4] in the agent's env, or any `EpisodeBatch`.

        With a `recorder`, every env step and replan of episode e is logged under
        `episode_names[e]` (default `episode_000`...), and the file is flushed at the end.
        """
        world = starts if hasattr(starts, "observe") else MazeEpisodes(self.env, starts)
        n_ep, cfg = world.n, self.config
        dim = self.planner.state_dim
        states = np.full((n_ep, cfg.max_steps + 1, dim), np.nan, dtype=np.float32)
        actions = np.full((n_ep, cfg.max_steps, world.action_dim), np.nan, dtype=np.float32)
        alive = np.ones(n_ep, dtype=bool)
        done_step = np.full(n_ep, cfg.max_steps)
        contact = np.zeros(n_ep, dtype=bool)
        rollout = Rollout(states, actions, done_step, contact)
        rollout.rewards = np.zeros((n_ep, cfg.max_steps), dtype=np.float64)
        rollout.terminated = np.zeros(n_ep, dtype=bool)

        states[:, 0] = world.observe()
        plan_start, chosen, last_plan = 0, None, None
        pairs = position_velocity_pairs(self.planner)
        names = episode_names or [f"episode_{e:03d}" for e in range(n_ep)]
        if len(names) != n_ep:
            world.close()
            raise DogError(f"{len(names)} episode names for {n_ep} episodes")
        log = recorder if recorder is not None and recorder.active else None
        in_force: list[dict[str, float]] = [{} for _ in range(n_ep)]
        if log is not None:
            for e in range(n_ep):
                log.new_trail(names[e])
                log.log_step(names[e], 0, states[e, 0], None)
        try:
            for t in range(cfg.max_steps):
                now = world.observe()
                if done_fn is not None:
                    finished = alive & done_fn(now)
                    done_step[finished] = t
                    alive &= ~finished
                    if log is not None:
                        for e in np.nonzero(finished)[0]:
                            log.log_event(names[e], t, f"goal reached after {t} env steps")
                if not alive.any():
                    break
                if chosen is None or self._goal_changed or t - plan_start >= cfg.replan_every:
                    history = None
                    if self.goal.needs_history:
                        history = torch.from_numpy(np.nan_to_num(states[:, : t + 1]))
                    init = None
                    if cfg.warm_start and last_plan is not None and not self._goal_changed:
                        init = warm_start_plans(last_plan.plans, t - plan_start, self.planner.stride, now, *pairs)
                    plan = sample_plans(
                        self.planner, self.goal, now, self.settings, seed=seed + t, history=history, init=init
                    )
                    last_plan = plan
                    rollout.plan_seconds.append(plan.seconds)
                    if keep_plans:
                        rollout.plans.append(plan)
                    if log is not None:
                        self._log_replan(log, names, alive, t, plan, in_force)
                    chosen = with_path_velocities(plan.best(), *pairs, cfg.path_velocity)
                    plan_start, self._goal_changed = t, False
                due = due_plan_step(t - plan_start, self.planner.stride, self.planner.horizon, cfg.lookahead)
                waypoint = held_waypoints(chosen[:, due], now, cfg.held_dims)
                act = self.executor.act(torch.from_numpy(now), torch.from_numpy(waypoint.astype(np.float32)))
                act = act.numpy().astype(np.float64)
                for e in np.nonzero(alive)[0]:
                    reward, terminated = world.step(e, act[e])
                    rollout.rewards[e, t] = reward
                    contact[e] |= world.touched_obstacle(e)
                    if terminated:
                        rollout.terminated[e] = True
                        done_step[e] = t + 1
                after = world.observe()
                actions[alive, t] = act[alive]
                states[alive, t + 1] = after[alive]
                if log is not None:
                    for e in np.nonzero(alive)[0]:
                        log.log_step(names[e], t + 1, states[e, t + 1], act[e], in_force[e])
                alive &= ~rollout.terminated
        finally:
            world.close()
            if log is not None:
                for e in range(n_ep):
                    log.end_episode(names[e], int(np.isfinite(states[e, :, 0]).sum()) - 1)
                try:
                    log.flush()
                except RecordingError as err:
                    rollout.recording_error = str(err)
        return rollout

    def _log_replan(self, log: RerunRecorder, names, alive, t: int, plan: Plan, in_force: list) -> None:
        """Log episode e's plans, and remember the chosen plan's energies for its step logs."""
        spec, settings = self.goal.to_spec(), self.settings.describe()
        for e in np.nonzero(alive)[0]:
            c = int(plan.chosen[e])
            if self._goal_changed:
                log.log_event(names[e], t, f"goal: {spec or '(none)'}")
            log.log_replan(names[e], t, plan.plans[e], plan.energy[e], c, spec, settings, plan.seconds * 1000)
            in_force[e] = {"total": float(plan.energy[e, c])} | {k: float(v[e, c]) for k, v in plan.terms.items()}
