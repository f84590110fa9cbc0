"""Soft Actor-Critic (stable-baselines3) as a body's behaviour policy, the way D4RL made its data.

ARS's linear policy plateaus on Walker2d (docs/locomotion.md); D4RL trained SAC for every body, so
this module trains stable-baselines3's SAC and keeps what D4RL kept: the actor evaluated every
`eval_interval` env steps (the best snapshot is the expert, the one nearest a third of its return the
medium) and the replay buffer up to the medium snapshot (medium-replay).

The actor is exported as plain arrays (`MLPPolicy`: safetensors plus JSON, never SB3's pickled zip)
and run in numpy, so recording needs neither torch nor stable-baselines3. Training is seeded and
single-threaded, so a re-run from the same seed repeats the run: medium-replay is re-recorded by
re-running SAC to the medium snapshot, as ARS's replay is (`datasets.replay_training`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.locomotion.policy_files import read_policy_files, write_policy_files
from dog_core.worlds.locomotion.rollouts import Episode, RolloutPool

MLP_POLICY_FORMAT = "dog-mlp-policy-v1"


@dataclass
class MLPPolicy:
    """a = low + (tanh(mu(relu(...relu(W0 obs + b0)...))) + 1) (high - low) / 2: SAC's deterministic
    actor (the mean of its squashed Gaussian), in numpy."""

    weights: list[np.ndarray]  # [out, in] per layer, the last one `mu`
    biases: list[np.ndarray]
    action_low: np.ndarray
    action_high: np.ndarray

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    def act(self, obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32)
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.maximum(h @ w.T + b, 0.0)
        a = np.tanh(h @ self.weights[-1].T + self.biases[-1]).astype(np.float64)
        return self.action_low + (a + 1.0) * 0.5 * (self.action_high - self.action_low)

    def save(self, stem: str | Path, meta: dict | None = None) -> None:
        """Write `stem.safetensors` (the arrays) and `stem.json` (what they are and where from)."""
        tensors = {"action_low": self.action_low.astype(np.float64), "action_high": self.action_high.astype(np.float64)}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            tensors[f"layer{i}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            tensors[f"layer{i}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        info = {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "layers": len(self.weights), **(meta or {})}
        write_policy_files(stem, tensors, MLP_POLICY_FORMAT, info)

    @classmethod
    def load(cls, stem: str | Path) -> tuple[MLPPolicy, dict]:
        """Read a policy written by `save`; a missing or corrupt file is a one-line DogError."""
        t, meta = read_policy_files(stem, MLP_POLICY_FORMAT)
        st = Path(stem).with_suffix(".safetensors")
        if not isinstance(meta.get("layers"), int):
            raise DogError(f"policy file {st.with_suffix('.json')} does not say how many layers it has")
        n = meta["layers"]
        names = [f"layer{i}.{k}" for i in range(n) for k in ("weight", "bias")] + ["action_low", "action_high"]
        missing = [k for k in names if k not in t]
        if missing or n < 1:
            raise DogError(f"policy file {st} lacks {', '.join(missing) or 'its layers'}")
        ws = [t[f"layer{i}.weight"] for i in range(n)]
        bs = [t[f"layer{i}.bias"] for i in range(n)]
        ok = all(w.ndim == 2 and b.shape == (w.shape[0],) for w, b in zip(ws, bs, strict=True))
        ok = ok and all(ws[i + 1].shape[1] == ws[i].shape[0] for i in range(n - 1))
        ok = ok and ws[0].shape[1] == meta.get("obs_dim") and ws[-1].shape[0] == meta.get("act_dim")
        ok = ok and t["action_low"].shape == t["action_high"].shape == (ws[-1].shape[0],)
        if not ok:
            raise DogError(f"policy file {st} has inconsistent shapes")
        if not all(np.isfinite(a).all() for a in t.values()):
            raise DogError(f"policy file {st} holds non-finite weights")
        return cls(ws, bs, t["action_low"].astype(np.float64), t["action_high"].astype(np.float64)), meta


@dataclass(frozen=True)
class SACConfig:
    """stable-baselines3 SAC with its defaults (D4RL's own SAC used the same 256x256 networks)."""

    env_id: str = "Walker2d-v5"
    total_steps: int = 290_000
    learning_starts: int = 10_000
    """Env steps of uniformly random actions before the first update (SB3's default is 100)."""
    eval_every: int = 10_000
    """Env steps between evaluated snapshots (a run shorter than 4 of them evaluates 4 times)."""
    eval_episodes: int = 5
    max_episode_steps: int = 1000
    seed: int = 0
    threads: int = 1
    """torch threads: one keeps the run deterministic and leaves the other core free."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "eval_every", "eval_episodes", "threads"):
            if getattr(self, name) <= 0:
                raise DogError(f"SAC {name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.learning_starts < self.total_steps:
            raise DogError(f"SAC learning_starts must be in [0, total_steps), got {self.learning_starts}")

    @property
    def eval_interval(self) -> int:
        return min(self.eval_every, max(1, self.total_steps // 4))


def sac_config_from_dict(data: dict) -> SACConfig:
    try:
        return SACConfig(**data)
    except TypeError as e:
        raise DogError(f"not a SAC config: {e}") from None


@dataclass
class SACSnapshot:
    step: int
    policy: MLPPolicy
    eval_mean: float
    eval_std: float


@dataclass
class SACResult:
    snapshots: list[SACSnapshot]
    curve: list[dict]
    """One entry per evaluation: env steps, eval return mean and std, training episodes so far."""
    replay: list[Episode]
    """The replay buffer's transitions as episodes (the last one cut where training stopped)."""
    wall_s: float
    env_steps: int
    """Env steps trained: the config's, or the last snapshot's when Ctrl-C stopped the run early
    (the replay buffer is cut there too; a re-run from the seed repeats every step before it)."""

    @property
    def best(self) -> SACSnapshot:
        return max(self.snapshots, key=lambda s: (s.eval_mean, -s.step))


def _actor_policy(model) -> MLPPolicy:
    """The SB3 actor's deterministic path as arrays: latent_pi (Linear, ReLU, ...) then mu."""
    import torch

    linears = [m for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)] + [model.actor.mu]
    space = model.action_space
    return MLPPolicy(
        [m.weight.detach().cpu().numpy().copy() for m in linears],
        [m.bias.detach().cpu().numpy().copy() for m in linears],
        np.asarray(space.low, dtype=np.float64),
        np.asarray(space.high, dtype=np.float64),
    )


def replay_episodes(buffer, n: int) -> list[Episode]:
    """The first n transitions of an SB3 replay buffer (one env) as episodes; an episode still
    running at n ends there with a truncation."""
    obs, nxt = buffer.observations[:n, 0], buffer.next_observations[:n, 0]
    act, rew = buffer.actions[:n, 0], buffer.rewards[:n, 0]
    done, timeout = buffer.dones[:n, 0] > 0, buffer.timeouts[:n, 0] > 0
    ends = list(np.flatnonzero(done) + 1)
    if not ends or ends[-1] != n:
        ends.append(n)
    episodes, start = [], 0
    for end in ends:
        t = end - start
        term = np.zeros(t, dtype=bool)
        trunc = np.zeros(t, dtype=bool)
        last = end - 1
        (trunc if (timeout[last] or not done[last]) else term)[-1] = True
        o = np.concatenate([obs[start:end], nxt[last : last + 1]]).astype(np.float64)
        episodes.append(
            Episode(o, act[start:end].astype(np.float32), rew[start:end].astype(np.float64), term, trunc, -1)
        )
        start = end
    return episodes


def train_sac(
    config: SACConfig,
    eval_seeds: list[int],
    stop_at_step: int | None = None,
    progress: bool = True,
    on_eval: Callable[[dict], None] | None = None,
) -> SACResult:
    """Train SAC on `config.env_id`; every `eval_every` steps the actor is evaluated (deterministic,
    numpy, the direct MuJoCo step) from `eval_seeds` and kept as a snapshot. `stop_at_step` stops
    early (the medium-replay re-run)."""
    try:
        import torch
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError as e:
        raise DogError(f"SAC needs stable-baselines3 ({e}); install the project with `pip install -e .`") from None
    import gymnasium as gym

    torch.set_num_threads(config.threads)
    total = config.total_steps if stop_at_step is None else min(stop_at_step, config.total_steps)
    env = gym.make(config.env_id, max_episode_steps=config.max_episode_steps)
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=config.learning_starts,
        buffer_size=config.total_steps,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    snapshots: list[SACSnapshot] = []
    curve: list[dict] = []
    pool = RolloutPool(config.env_id, config.max_episode_steps, 1)

    bar = tqdm(total=total, desc=f"SAC {config.env_id}", unit="step", unit_scale=True, disable=not progress)

    class Evaluate(BaseCallback):
        """Runs after each env step and before that step's update, as a snapshot must (the re-run
        to `stop_at_step` takes its last actor here too, so both runs' actors match)."""

        def _on_step(self) -> bool:
            step = self.num_timesteps
            bar.update(1)
            if stop_at_step is not None and step == total:
                snapshots.append(SACSnapshot(step, _actor_policy(self.model), float("nan"), float("nan")))
            elif stop_at_step is None and step % config.eval_interval == 0:
                policy = _actor_policy(self.model)
                rets = np.array([pool.runner.run_policy(policy.act, s).ret for s in eval_seeds])
                snapshots.append(SACSnapshot(step, policy, float(rets.mean()), float(rets.std())))
                entry = {"env_steps": step, "eval_mean": float(rets.mean()), "eval_std": float(rets.std())}
                entry["episodes"] = int(self.model._episode_num)
                curve.append(entry)
                if on_eval is not None:
                    on_eval(entry)
            return True

    t0 = time.perf_counter()
    stopped = False
    try:
        model.learn(total_timesteps=total, callback=Evaluate())
    except KeyboardInterrupt:
        if stop_at_step is not None or not snapshots:
            raise
        stopped = True  # Ctrl-C: keep the evaluated snapshots (a long run stopped when its time is up)
    finally:
        pool.close()
        bar.close()
    steps = snapshots[-1].step if stopped else total
    if stopped:
        tqdm.write(f"  SAC stopped by Ctrl-C: keeping the {len(snapshots)} snapshots up to step {steps:,}")
    replay = replay_episodes(model.replay_buffer, steps)
    env.close()
    return SACResult(snapshots, curve, replay, time.perf_counter() - t0, steps)


def sac_config_dict(config: SACConfig) -> dict:
    return asdict(config)
