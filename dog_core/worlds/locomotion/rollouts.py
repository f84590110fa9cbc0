"""Episodes of an affine policy on a locomotion env, in this process or spread over worker
processes: what ARS trains on and what the datasets record. For Hopper-v5, Walker2d-v5 and
HalfCheetah-v5 with their default parameters a step is done on MuJoCo directly (`direct_step`),
about 1.4x gymnasium's `env.step` with the same floats."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from dog_core.errors import DogError
from dog_core.worlds.locomotion.body_env import (
    halfcheetah_step,
    is_default_halfcheetah_v5,
    is_default_walker2d_v5,
    walker2d_step,
)
from dog_core.worlds.locomotion.env import hopper_step, is_default_hopper_v5


def direct_step(u) -> Callable | None:
    """The direct MuJoCo step (`hopper_step` and its peers) for an unwrapped env with its default
    parameters, or None for any other env (which then goes through `env.step`)."""
    for is_default, step in (
        (is_default_hopper_v5, hopper_step),
        (is_default_walker2d_v5, walker2d_step),
        (is_default_halfcheetah_v5, halfcheetah_step),
    ):
        if is_default(u):
            return step
    return None


@dataclass
class Episode:
    """One episode: observations [T+1, D] (the last is the final state), the rest [T]."""

    observations: np.ndarray
    actions: np.ndarray  # float32, as applied
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    seed: int

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def ret(self) -> float:
        return float(self.rewards.sum())

    def first(self, n: int) -> Episode:
        """The first n steps; a cut ends the episode with a truncation."""
        if self.steps <= n:
            return self
        trunc = self.truncations[:n].copy()
        trunc[-1] = True
        term = self.terminations[:n].copy()
        return Episode(self.observations[: n + 1], self.actions[:n], self.rewards[:n], term, trunc, self.seed)


class EpisodeRunner:
    """Runs episodes of an affine policy in one env, each from `env.reset(seed=...)`.

    For gymnasium's Hopper-v5, Walker2d-v5 and HalfCheetah-v5 with their default parameters the
    step is done on MuJoCo directly (same physics call, observation, reward and health check as the
    env's `step`, without the wrappers, the info dict and `mj_rnePostConstraint`, whose outputs
    these bodies never read); any other env goes through `env.step`.
    """

    def __init__(self, env_id: str, max_episode_steps: int, direct: bool = True) -> None:

        try:
            self.env = gym.make(env_id)
        except gym.error.Error as e:
            raise DogError(f"cannot make env {env_id!r}: {e}") from None
        self.max_episode_steps = max_episode_steps
        space = self.env.action_space
        self.action_low = np.asarray(space.low, dtype=np.float64)
        self.action_high = np.asarray(space.high, dtype=np.float64)
        self.action_dtype = space.dtype
        self.obs_dim = int(self.env.observation_space.shape[0])
        self.act_dim = int(space.shape[0])
        self.direct_step = direct_step(self.env.unwrapped) if direct else None
        self.direct = self.direct_step is not None

    def run(
        self,
        w: np.ndarray,
        b: np.ndarray,
        seed: int,
        action_noise: float = 0.0,
        offsets: np.ndarray | None = None,
        other: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> Episode:
        """One episode of a = clip(w @ obs + b [+ N(0, action_noise)] [+ offsets[t]]) from reset
        seed `seed`; `offsets` [max_episode_steps, A] is a per-step change of the policy's bias.
        `other` = (w2, b2, share [max_episode_steps]) mixes in a second affine policy: at step t the
        action is (1 - share[t]) (w obs + b) + share[t] (w2 obs + b2), so a share of 0 or 1 switches
        between the two policies mid-episode."""
        t_max = self.max_episode_steps
        noise = self._noise(seed, action_noise)
        if offsets is not None:
            if offsets.shape != (t_max, self.act_dim):
                raise DogError(f"action offsets must be shaped {(t_max, self.act_dim)}, got {offsets.shape}")
            noise = offsets if noise is None else noise + offsets
        if other is not None:
            w2, b2, share = other
            if share.shape != (t_max,):
                raise DogError(f"the policy share must be shaped {(t_max,)}, got {share.shape}")
            keep = 1.0 - share  # a share of exactly 0 or 1 gives one policy's floats exactly
            w = keep[:, None, None] * w[None] + share[:, None, None] * w2[None]  # [T, A, D]: each step's policy
            b = keep[:, None] * b[None] + share[:, None] * b2[None]
            return self._episode(seed, noise, lambda t, o: w[t] @ o + b[t])
        return self._episode(seed, noise, lambda t, o: w @ o + b)

    def run_policy(self, act_fn: Callable[[np.ndarray], np.ndarray], seed: int, action_noise: float = 0.0) -> Episode:
        """One episode of a = clip(act_fn(obs) [+ N(0, action_noise)]) from reset seed `seed`: any
        policy (SAC's actor)."""
        noise = self._noise(seed, action_noise)
        return self._episode(seed, noise, lambda t, o: np.array(act_fn(o), dtype=np.float64))

    def _noise(self, seed: int, action_noise: float) -> np.ndarray | None:
        if action_noise <= 0:
            return None
        return np.random.default_rng([int(seed), 7]).normal(
            0.0, action_noise, size=(self.max_episode_steps, self.act_dim)
        )

    def _episode(self, seed: int, noise: np.ndarray | None, action_at: Callable) -> Episode:
        """Reset with `seed`, then step a = clip(action_at(t, obs) [+ noise[t]]) until the env ends
        the episode or `max_episode_steps`."""
        obs0, _ = self.env.reset(seed=int(seed))
        t_max = self.max_episode_steps
        obs = np.empty((t_max + 1, self.obs_dim))
        act = np.empty((t_max, self.act_dim), dtype=self.action_dtype)
        rew = np.empty(t_max)
        obs[0] = obs0
        loop = self._loop_direct if self.direct else self._loop_gym
        t, terminated = loop(action_at, noise, obs, act, rew)
        term = np.zeros(t, dtype=bool)
        trunc = np.zeros(t, dtype=bool)
        (term if terminated else trunc)[-1] = True
        return Episode(obs[: t + 1].copy(), act[:t].copy(), rew[:t].copy(), term, trunc, int(seed))

    def _loop_gym(self, action_at, noise, obs, act, rew) -> tuple[int, bool]:
        step = self.env.unwrapped.step
        lo, hi = self.action_low, self.action_high
        for t in range(len(act)):
            a = action_at(t, obs[t])
            if noise is not None:
                a += noise[t]
            np.clip(a, lo, hi, out=a)
            act[t] = a
            o, r, terminated, _, _ = step(act[t])
            obs[t + 1] = o
            rew[t] = r
            if terminated:
                return t + 1, True
        return len(act), False

    def _loop_direct(self, action_at, noise, obs, act, rew) -> tuple[int, bool]:
        """The env's step arithmetic, in the same order, so the floats come out the same."""
        u, step = self.env.unwrapped, self.direct_step
        model, data, nstep, dt = u.model, u.data, u.frame_skip, u.dt
        lo, hi = self.action_low, self.action_high
        for t in range(len(act)):
            a = action_at(t, obs[t])
            if noise is not None:
                a += noise[t]
            np.clip(a, lo, hi, out=a)
            act[t] = a
            rew[t], healthy = step(model, data, act[t], nstep, dt, obs[t + 1])
            if not healthy:
                return t + 1, True
        return len(act), False


# Worker processes: each holds one runner, built once.
_RUNNER: EpisodeRunner | None = None


def _init_worker(env_id: str, max_episode_steps: int) -> None:
    global _RUNNER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _RUNNER = EpisodeRunner(env_id, max_episode_steps)


def _run_job(runner: EpisodeRunner, job: tuple) -> Episode:
    """(w, b, seed, ...) runs the affine path; (policy, seed[, noise]) any policy with `.act`."""
    if hasattr(job[0], "act"):
        return runner.run_policy(job[0].act, *job[1:])
    return runner.run(*job)


def _run_jobs(jobs: list[tuple]) -> list[Episode]:
    assert _RUNNER is not None
    return [_run_job(_RUNNER, job) for job in jobs]


class RolloutPool:
    """Runs batches of episodes in this process (workers=1) or in worker processes, in order."""

    def __init__(self, env_id: str, max_episode_steps: int, workers: int = 1) -> None:
        self.runner = EpisodeRunner(env_id, max_episode_steps)
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        if workers > 1:
            import multiprocessing

            self._pool = ProcessPoolExecutor(
                max_workers=workers,
                # fork on Linux: workers start at once and need no `if __name__ == "__main__"` guard
                mp_context=multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn"),
                initializer=_init_worker,
                initargs=(env_id, max_episode_steps),
            )

    def run(self, jobs: Sequence[tuple]) -> list[Episode]:
        """The episodes of `jobs` (w, b, reset seed, action noise[, action offsets[, other policy]], or
        policy, reset seed[, action noise]), in order."""
        jobs = list(jobs)
        if self._pool is None or len(jobs) < 2:
            return [_run_job(self.runner, j) for j in jobs]
        k = min(self.workers, len(jobs))
        # interleaved chunks balance short and long episodes; the results are put back in order
        chunks = [jobs[i::k] for i in range(k)]
        parts = list(self._pool.map(_run_jobs, chunks))
        out: list[Episode | None] = [None] * len(jobs)
        for i, part in enumerate(parts):
            for j, ep in enumerate(part):
                out[i + j * k] = ep
        return out  # type: ignore[return-value]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def __enter__(self) -> RolloutPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
