"""Augmented Random Search (Mania, Guy & Recht 2018, "V2-t"): a behaviour policy trained here.

The D4RL locomotion datasets cannot be downloaded here, so the project trains its own behaviour
policy. ARS V2-t fits a linear policy a = M (x - mu) / sigma on running estimates of the state's
mean and std, by evaluating N random directions of the weights (each +nu delta and -nu delta),
keeping the b directions whose better side scored highest, and stepping along them scaled by the
std of their returns. It reaches expert returns on Hopper in minutes of CPU, and everything it does
follows from one seed: the directions and the env reset seeds come from one numpy Generator in the
main process, so a run with any number of worker processes gives the same policy bit for bit.

Policies are stored as safetensors (weights, state mean and std) plus a JSON sidecar, never pickle.

Speed: Hopper-v5's physics (RK4, 4 substeps) costs most of each step, so `EpisodeRunner` steps
MuJoCo directly for Hopper-v5 (about 1.4x gymnasium's `env.step`, with the same observations,
rewards and terminations: tests/test_hopper_data.py checks them equal) and `ARSConfig.workers`
spreads the rollouts over processes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.locomotion.policy_files import read_policy_files, write_policy_files
from dog_core.worlds.locomotion.rollouts import Episode, EpisodeRunner, RolloutPool  # noqa: F401 (Episode: annotations)

POLICY_FORMAT = "dog-linear-policy-v1"


# --------------------------------------------------------------------------------------------------
# The policy


@dataclass
class LinearPolicy:
    """a = clip(weights @ (obs - obs_mean) / obs_std, low, high): ARS's normalised linear policy."""

    weights: np.ndarray  # [A, D] float64
    obs_mean: np.ndarray  # [D] float64
    obs_std: np.ndarray  # [D] float64
    action_low: np.ndarray  # [A]
    action_high: np.ndarray  # [A]

    def affine(self, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(W, b) with a = clip(W @ obs + b): the normalisation folded in, for fast rollouts."""
        m = self.weights if weights is None else weights
        w = m / self.obs_std
        return w, -(w @ self.obs_mean)

    def act(self, obs: np.ndarray) -> np.ndarray:
        w, b = self.affine()
        obs = np.asarray(obs, dtype=np.float64)
        a = w @ obs + b if obs.ndim == 1 else obs @ w.T + b
        return np.clip(a, self.action_low, self.action_high)

    def save(self, stem: str | Path, meta: dict | None = None) -> None:
        """Write `stem.safetensors` (the arrays) and `stem.json` (what they are and where from)."""
        names = ("weights", "obs_mean", "obs_std", "action_low", "action_high")
        tensors = {n: np.ascontiguousarray(getattr(self, n), dtype=np.float64) for n in names}
        info = {"obs_dim": int(self.weights.shape[1]), "act_dim": int(self.weights.shape[0]), **(meta or {})}
        write_policy_files(stem, tensors, POLICY_FORMAT, info)

    @classmethod
    def load(cls, stem: str | Path) -> tuple[LinearPolicy, dict]:
        """Read a policy written by `save`; a missing or corrupt file is a one-line DogError."""
        t, meta = read_policy_files(stem, POLICY_FORMAT)
        st = Path(stem).with_suffix(".safetensors")
        names = ("weights", "obs_mean", "obs_std", "action_low", "action_high")
        missing = [n for n in names if n not in t]
        if missing:
            raise DogError(f"policy file {st} lacks {', '.join(missing)}")
        w = t["weights"]
        a, d = w.shape if w.ndim == 2 else (-1, -1)
        shapes_ok = all(t[n].shape == (d,) for n in names[1:3]) and all(t[n].shape == (a,) for n in names[3:])
        if w.ndim != 2 or not shapes_ok or d != meta.get("obs_dim") or a != meta.get("act_dim"):
            raise DogError(f"policy file {st} has inconsistent shapes (weights {tuple(w.shape)})")
        if not all(np.isfinite(t[n]).all() for n in names) or not (t["obs_std"] > 0).all():
            raise DogError(f"policy file {st} holds non-finite weights or a non-positive std")
        return cls(**{n: t[n].astype(np.float64) for n in names}), meta


class RunningStat:
    """Running mean and std of states (Chan et al.'s parallel merge), as ARS V2 normalises them."""

    def __init__(self, dim: int) -> None:
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def merge(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        if len(x) == 0:
            return
        nb, mb = len(x), x.mean(axis=0)
        m2b = ((x - mb) ** 2).sum(axis=0)
        n = self.n + nb
        delta = mb - self.mean
        self.mean = self.mean + delta * (nb / n)
        self.m2 = self.m2 + m2b + delta**2 * (self.n * nb / n)
        self.n = n

    @property
    def std(self) -> np.ndarray:
        """The state std; 1 until two states were seen, and for any dim that never varied."""
        if self.n < 2:
            return np.ones_like(self.mean)
        s = np.sqrt(self.m2 / (self.n - 1))
        return np.where(s < 1e-8, 1.0, s)


class FrozenStat:
    """A normalisation that stays put: a fine-tuning keeps its policy's, so the two blend linearly."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        self.mean, self.std = mean.copy(), std.copy()

    def merge(self, x: np.ndarray) -> None:
        pass


# --------------------------------------------------------------------------------------------------
# Episodes


def evaluate(policy: LinearPolicy, pool: RolloutPool, seeds: Sequence[int], action_noise: float = 0.0) -> list[Episode]:
    """Episodes of `policy` from the given reset seeds."""
    w, b = policy.affine()
    return pool.run([(w, b, int(s), action_noise) for s in seeds])


# --------------------------------------------------------------------------------------------------
# Training


@dataclass
class Task:
    """What ARS optimises, when it is not the env's own return: the job that runs an episode of the
    affine policy (w, b) from a reset seed, and the score of that episode. Fine-tuning (`init`)
    keeps `init`'s state normalisation, so the result blends linearly with it."""

    job: Callable[[np.ndarray, np.ndarray, int], tuple]
    """(w, b, reset seed) -> a `RolloutPool` job."""
    score: Callable[[Episode], float]
    init: LinearPolicy


@dataclass(frozen=True)
class ARSConfig:
    """ARS V2-t. The defaults are the paper's Hopper settings (its Table 9: alpha 0.01, nu 0.025,
    N 8, b 4, alive bonus shifted out of the training reward)."""

    env_id: str = "Hopper-v5"
    iterations: int = 300
    """Policy updates."""
    directions: int = 8
    """N: random directions per update (2N episodes)."""
    top_directions: int = 4
    """b: directions kept for the update, ranked by max(r+, r-)."""
    step_size: float = 0.01
    """alpha."""
    noise: float = 0.025
    """nu: the perturbation scale."""
    reward_shift: float = 1.0
    """Subtracted from every training reward (Hopper's alive bonus, so that standing still is not a
    local optimum); the returns reported are the env's own."""
    max_episode_steps: int = 1000
    eval_every: int = 10
    """Evaluate the unperturbed policy every this many updates (and before the first)."""
    eval_episodes: int = 5
    seed: int = 0
    workers: int = 1
    """Processes for the rollouts; the result does not depend on it."""
    stop_return: float | None = None
    """Stop early once an evaluation's mean return reaches this."""

    def __post_init__(self) -> None:
        for name in (
            "iterations",
            "directions",
            "top_directions",
            "max_episode_steps",
            "eval_every",
            "eval_episodes",
            "workers",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or v <= 0:
                raise DogError(f"ARS {name} must be a positive integer, got {v!r}")
        if self.top_directions > self.directions:
            raise DogError(f"ARS top_directions ({self.top_directions}) exceeds directions ({self.directions})")
        for name in ("step_size", "noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DogError(f"ARS {name} must be a finite number > 0, got {v!r}")


@dataclass
class Snapshot:
    """The policy after `iteration` updates, with its evaluation."""

    iteration: int
    policy: LinearPolicy
    eval_mean: float
    eval_std: float
    env_steps: int
    """Training env steps run before this snapshot."""


@dataclass
class ARSResult:
    """What a training run produced: the final policy, the evaluated snapshots and the curve."""

    config: ARSConfig
    policy: LinearPolicy
    snapshots: list[Snapshot]
    curve: list[dict] = field(default_factory=list)
    """Per update: iteration, mean and max return of its 2N episodes, env steps so far."""
    env_steps: int = 0
    wall_s: float = 0.0
    log: list[Episode] = field(default_factory=list)
    """Every training episode in order, when `train(..., record=True)`."""

    @property
    def best(self) -> Snapshot:
        return max(self.snapshots, key=lambda s: s.eval_mean)


def eval_seeds(seed: int, n: int) -> list[int]:
    """Fixed reset seeds for evaluations: the same for every snapshot of a run, apart from training's."""
    return [int(s) for s in np.random.default_rng([seed, 1]).integers(0, 2**31 - 1, size=n)]


def train(
    config: ARSConfig,
    progress: bool = True,
    stop_at_iteration: int | None = None,
    record: bool = False,
    evaluate_snapshots: bool = True,
    on_snapshot: Callable[[Snapshot], None] | None = None,
    task: Task | None = None,
) -> ARSResult:
    """Run ARS V2-t. With `record`, keep every training episode (for medium-replay); with
    `stop_at_iteration=k`, stop after k updates (replaying a run's start bit for bit); with `task`,
    fine-tune `task.init` for `task.score` (its snapshots' evaluations are scores, not returns)."""
    rng = np.random.default_rng(config.seed)
    t0 = time.perf_counter()
    iterations = config.iterations if stop_at_iteration is None else min(stop_at_iteration, config.iterations)
    with RolloutPool(config.env_id, config.max_episode_steps, config.workers) as pool:
        r = pool.runner
        d, a = r.obs_dim, r.act_dim
        weights = np.zeros((a, d))
        stat: RunningStat | FrozenStat = RunningStat(d)
        if task is not None:
            if task.init.weights.shape != (a, d):
                raise DogError(f"the policy to fine-tune is shaped {task.init.weights.shape}, the env needs {(a, d)}")
            weights = task.init.weights.copy()
            stat = FrozenStat(task.init.obs_mean, task.init.obs_std)

        def job(w: np.ndarray, b: np.ndarray, seed: int) -> tuple:
            return (w, b, seed, 0.0) if task is None else task.job(w, b, seed)

        def scores(episodes: list[Episode]) -> np.ndarray:
            if task is None:
                return np.array([e.ret - config.reward_shift * e.steps for e in episodes])
            return np.array([task.score(e) for e in episodes])

        seeds_eval = eval_seeds(config.seed, config.eval_episodes)
        result = ARSResult(config=config, policy=_policy(weights, stat, r), snapshots=[])
        steps = 0

        def snapshot(it: int) -> bool:
            policy = _policy(weights, stat, r)
            result.policy = policy
            if not evaluate_snapshots:
                return False
            w, b = policy.affine()
            eps = pool.run([job(w, b, s) for s in seeds_eval])
            rets = [e.ret for e in eps] if task is None else list(scores(eps))
            snap = Snapshot(it, policy, float(np.mean(rets)), float(np.std(rets)), steps)
            result.snapshots.append(snap)
            if on_snapshot is not None:
                on_snapshot(snap)
            return config.stop_return is not None and snap.eval_mean >= config.stop_return

        stop = snapshot(0)
        bar = tqdm(total=iterations, desc="ARS", unit="it", disable=not progress)
        try:
            it = 0
            while it < iterations and not stop:
                deltas = rng.standard_normal((config.directions, a, d))
                seeds = rng.integers(0, 2**31 - 1, size=config.directions)
                std = stat.std
                jobs = []
                for k in range(config.directions):
                    for sign in (1.0, -1.0):
                        w = (weights + sign * config.noise * deltas[k]) / std
                        # same reset seed for a direction's two sides: a fairer comparison of the pair
                        jobs.append(job(w, -(w @ stat.mean), int(seeds[k])))
                episodes = pool.run(jobs)
                rets = np.array([e.ret for e in episodes]).reshape(config.directions, 2)
                lens = np.array([e.steps for e in episodes]).reshape(config.directions, 2)
                shifted = scores(episodes).reshape(config.directions, 2)
                top = np.argsort(-shifted.max(axis=1), kind="stable")[: config.top_directions]
                sel = shifted[top]
                sigma = float(sel.std())
                if sigma > 0:
                    g = np.tensordot(sel[:, 0] - sel[:, 1], deltas[top], axes=1) / (config.top_directions * sigma)
                    weights = weights + config.step_size * g
                for e in episodes:
                    stat.merge(e.observations[:-1])
                steps += int(lens.sum())
                if record:
                    result.log.extend(episodes)
                it += 1
                result.curve.append(
                    {
                        "iteration": it,
                        "mean_return": float(rets.mean()),
                        "max_return": float(rets.max()),
                        "env_steps": steps,
                    }
                )
                if it % config.eval_every == 0 or it == iterations:
                    stop = snapshot(it)
                else:
                    result.policy = _policy(weights, stat, r)
                post = {"ret": f"{rets.mean():.0f}", "steps": f"{steps:,}"}
                if result.snapshots:
                    post["best_eval"] = f"{result.best.eval_mean:.0f}"
                bar.set_postfix(post)
                bar.update(1)
        finally:
            bar.close()
    result.env_steps = steps
    result.wall_s = time.perf_counter() - t0
    return result


def _policy(weights: np.ndarray, stat: RunningStat, runner: EpisodeRunner) -> LinearPolicy:
    return LinearPolicy(
        weights=weights.copy(),
        obs_mean=stat.mean.copy(),
        obs_std=stat.std.copy(),
        action_low=runner.action_low.copy(),
        action_high=runner.action_high.copy(),
    )


def config_dict(config: ARSConfig) -> dict:
    """The config as JSON-ready data."""
    return asdict(config)


def config_from_dict(data: dict) -> ARSConfig:
    """An ARSConfig from `config_dict`'s output; unknown keys are a DogError."""
    known = set(ARSConfig.__dataclass_fields__)
    bad = sorted(set(data) - known)
    if bad:
        raise DogError(f"unknown ARS config keys: {', '.join(bad)}")
    return ARSConfig(**data)
