"""A body's behaviour policies, trained here because D4RL's cannot be downloaded: the expert, the
medium (the snapshot nearest a third of the expert's return) and the record of the run they came
from, which medium-replay replays. Two learners: ARS (`ars.py`, a linear policy: the hopper and
HalfCheetah) and SAC (`sac.py`, an MLP actor: Walker2d, where ARS plateaus). The files (safetensors
plus JSON, and `training.json`, the whole run) live in `assets/policies/<body>/`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.locomotion.ars import ARSConfig, LinearPolicy, config_dict, config_from_dict, evaluate, train
from dog_core.worlds.locomotion.policy_files import policy_format
from dog_core.worlds.locomotion.rollouts import Episode, RolloutPool
from dog_core.worlds.locomotion.sac import (
    MLP_POLICY_FORMAT,
    MLPPolicy,
    SACConfig,
    sac_config_dict,
    sac_config_from_dict,
    train_sac,
)

MEDIUM_FRACTION = 1 / 3
Policy = LinearPolicy | MLPPolicy


@dataclass
class Behaviour:
    """The expert and medium policies and the record of the run (ARS or SAC) they came from."""

    expert: Policy
    medium: Policy
    expert_meta: dict
    medium_meta: dict
    training: dict
    """The learner's config, curve, every evaluated snapshot, the medium snapshot and timings;
    `algorithm` is "sac" for SAC (absent for ARS, the first learner)."""
    tall: LinearPolicy | None = None
    """The expert fine-tuned for a taller gait (`gaits`), where the policy dir holds one."""
    tall_meta: dict | None = None

    @property
    def medium_iteration(self) -> int:
        """ARS: the medium's update; SAC: its env steps of training."""
        return int(self.medium_meta["iteration"])

    @property
    def is_sac(self) -> bool:
        return self.training.get("algorithm") == "sac"

    def source(self) -> str:
        """What the policies are, for a dataset's description."""
        c = self.training["config"]
        if self.is_sac:
            steps = self.training.get("env_steps", c["total_steps"])
            return f"stable-baselines3 SAC (256x256 MLP actor) trained on {c['env_id']} (seed {c['seed']}, {steps:,} env steps)"
        return (
            f"ARS V2-t linear policy trained on {c['env_id']} (seed {c['seed']}, {c['directions']} directions, "
            f"top {c['top_directions']}, step {c['step_size']}, noise {c['noise']})"
        )


def _policy_dir(out_dir: str | Path) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DogError(f"cannot create policy dir {out}: {e.strerror}") from None
    return out


def _metas(config, algorithm: str, expert: tuple, medium: tuple, target: float) -> tuple[dict, dict]:
    """The expert's and the medium's JSON: (iteration, env steps of training, evaluation) each."""
    common = {"env_id": config.env_id, "seed": config.seed, "algorithm": algorithm}
    metas = []
    for role, (iteration, steps, evaluation) in (("expert", expert), ("medium", medium)):
        metas.append(
            {**common, "role": role, "iteration": iteration, "train_env_steps": steps, "evaluation": evaluation}
        )
    metas[1]["target_return"] = target
    return metas[0], metas[1]


def _final_eval_seeds(seed: int, n: int) -> list[int]:
    """Reset seeds for the reported evaluations: apart from training's and the datasets'."""
    return [int(s) for s in np.random.default_rng([seed, 2]).integers(0, 2**31 - 1, size=n)]


def _summary(episodes: list[Episode]) -> dict:
    rets = np.array([e.ret for e in episodes])
    return {
        "return_mean": float(rets.mean()),
        "return_std": float(rets.std()),
        "episode_steps_mean": float(np.mean([e.steps for e in episodes])),
        "episodes": len(episodes),
    }


def train_behaviour(
    config: ARSConfig, out_dir: str | Path, eval_episodes: int = 10, progress: bool = True
) -> Behaviour:
    """Train ARS, pick the expert and medium snapshots, evaluate both, write them to `out_dir`."""
    out = _policy_dir(out_dir)

    def log(s) -> None:
        if progress:
            tqdm.write(
                f"  ARS iteration {s.iteration}: eval return {s.eval_mean:.0f} +- {s.eval_std:.0f} ({s.env_steps:,} steps)"
            )

    result = train(config, progress=progress, on_snapshot=log)
    snaps = sorted(result.snapshots, key=lambda s: s.iteration)
    best = result.best
    seeds = _final_eval_seeds(config.seed, eval_episodes)
    with RolloutPool(config.env_id, config.max_episode_steps, config.workers) as pool:
        expert_eval = _summary(evaluate(best.policy, pool, seeds))
        target = MEDIUM_FRACTION * expert_eval["return_mean"]
        # the trained snapshot before the expert whose return is closest to the target
        candidates = [s for s in snaps if 0 < s.iteration <= best.iteration] or [best]
        medium = min(candidates, key=lambda s: (abs(s.eval_mean - target), s.iteration))
        medium_eval = _summary(evaluate(medium.policy, pool, seeds))
    expert_meta, medium_meta = _metas(
        config,
        "ARS V2-t (linear policy)",
        (best.iteration, best.env_steps, expert_eval),
        (medium.iteration, medium.env_steps, medium_eval),
        target,
    )
    training = {
        "config": config_dict(config),
        "env_steps": result.env_steps,
        "wall_s": result.wall_s,
        "steps_per_s": result.env_steps / result.wall_s if result.wall_s > 0 else None,
        "expert_iteration": best.iteration,
        "medium_iteration": medium.iteration,
        "medium_target_return": target,
        "final_eval_episodes": eval_episodes,
        "snapshots": [
            {"iteration": s.iteration, "eval_mean": s.eval_mean, "eval_std": s.eval_std, "env_steps": s.env_steps}
            for s in snaps
        ],
        "curve": result.curve,
    }
    best.policy.save(out / "expert", expert_meta)
    medium.policy.save(out / "medium", medium_meta)
    (out / "training.json").write_text(json.dumps(training, indent=1) + "\n")
    return Behaviour(best.policy, medium.policy, expert_meta, medium_meta, training)


def _load_policy(stem: Path) -> tuple[Policy, dict]:
    return MLPPolicy.load(stem) if policy_format(stem) == MLP_POLICY_FORMAT else LinearPolicy.load(stem)


def load_behaviour(directory: str | Path, scene: str = "hopper") -> Behaviour:
    """Read the files `train_behaviour` or `train_sac_behaviour` wrote; anything missing or corrupt
    is a one-line DogError."""
    d = Path(directory)
    if not d.is_dir():
        raise DogError(
            f"no behaviour policy at {d}; train one with `python -m dog_core generate --scene {scene} --policy-out {d}`"
        )
    expert, expert_meta = _load_policy(d / "expert")
    medium, medium_meta = _load_policy(d / "medium")
    path = d / "training.json"
    try:
        training = json.loads(path.read_text())
    except FileNotFoundError:
        raise DogError(f"policy dir {d} lacks training.json") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DogError(f"{path} is not valid JSON: {e}") from None
    if not isinstance(training, dict) or not isinstance(training.get("config"), dict):
        raise DogError(f"{path} does not hold a training config")
    if not isinstance(medium_meta.get("iteration"), int):
        raise DogError(f"{d / 'medium.json'} does not say at which iteration it was taken")
    sac = training.get("algorithm") == "sac"
    (sac_config_from_dict if sac else config_from_dict)(training["config"])  # validates it
    if sac != isinstance(expert, MLPPolicy):
        raise DogError(f"policy dir {d}: training.json and expert.json name different learners")
    tall, tall_meta = _load_policy(d / "tall") if (d / "tall.json").exists() else (None, None)
    return Behaviour(expert, medium, expert_meta, medium_meta, training, tall, tall_meta)


def replay_training(behaviour: Behaviour, workers: int, progress: bool = True) -> tuple[list[Episode], bool]:
    """Every training episode up to the medium snapshot, by re-running the learner from its seed
    (ARS: its updates' rollouts; SAC: its replay buffer); and whether the re-run reached the saved
    medium weights exactly."""
    k = behaviour.medium_iteration
    if k <= 0:
        raise DogError("the medium snapshot is the untrained policy: no training episodes precede it (train longer)")
    m = behaviour.medium
    if behaviour.is_sac:
        result = train_sac(sac_config_from_dict(behaviour.training["config"]), [], stop_at_step=k, progress=progress)
        got = result.snapshots[-1].policy
        same = all(np.array_equal(a, b) for a, b in zip(got.weights + got.biases, m.weights + m.biases, strict=True))
        return result.replay, same
    config = config_from_dict({**behaviour.training["config"], "workers": workers})
    result = train(config, progress=progress, stop_at_iteration=k, record=True, evaluate_snapshots=False)
    same = all(
        np.array_equal(a, b)
        for a, b in (
            (result.policy.weights, m.weights),
            (result.policy.obs_mean, m.obs_mean),
            (result.policy.obs_std, m.obs_std),
        )
    )
    return result.log, same


def train_sac_behaviour(
    config: SACConfig, out_dir: str | Path, eval_episodes: int = 10, progress: bool = True
) -> tuple[Behaviour, list[Episode]]:
    """Train SAC, pick the expert and medium snapshots, evaluate both, write them to `out_dir`;
    also the replay buffer up to the medium snapshot (medium-replay's episodes), so the run that
    made the policies needs no re-run to record it."""
    out = _policy_dir(out_dir)

    def log(entry: dict) -> None:
        if progress:
            tqdm.write(
                f"  SAC step {entry['env_steps']:,}: eval return {entry['eval_mean']:.0f} +- {entry['eval_std']:.0f}"
            )

    train_seeds = [int(s) for s in np.random.default_rng([config.seed, 1]).integers(0, 2**31 - 1, config.eval_episodes)]
    result = train_sac(config, train_seeds, progress=progress, on_eval=log)
    best = result.best
    seeds = _final_eval_seeds(config.seed, eval_episodes)
    with RolloutPool(config.env_id, config.max_episode_steps, 1) as pool:
        expert_eval = _summary(pool.run([(best.policy, s) for s in seeds]))
        target = MEDIUM_FRACTION * expert_eval["return_mean"]
        candidates = [s for s in result.snapshots if s.step <= best.step]
        medium = min(candidates, key=lambda s: (abs(s.eval_mean - target), s.step))
        medium_eval = _summary(pool.run([(medium.policy, s) for s in seeds]))
    expert_meta, medium_meta = _metas(
        config,
        "SAC (stable-baselines3, MLP actor)",
        (best.step, best.step, expert_eval),
        (medium.step, medium.step, medium_eval),
        target,
    )
    training = {
        "algorithm": "sac",
        "config": sac_config_dict(config),
        "env_steps": result.env_steps,
        "wall_s": result.wall_s,
        "steps_per_s": result.env_steps / result.wall_s if result.wall_s > 0 else None,
        "expert_iteration": best.step,
        "medium_iteration": medium.step,
        "medium_target_return": target,
        "final_eval_episodes": eval_episodes,
        "curve": result.curve,
    }
    best.policy.save(out / "expert", expert_meta)
    medium.policy.save(out / "medium", medium_meta)
    (out / "training.json").write_text(json.dumps(training, indent=1) + "\n")
    replay = _episodes_until(result.replay, medium.step)
    return Behaviour(best.policy, medium.policy, expert_meta, medium_meta, training), replay


def _episodes_until(episodes: list[Episode], n: int) -> list[Episode]:
    """The first n transitions of a run of episodes, the last one cut."""
    out, total = [], 0
    for ep in episodes:
        if total >= n:
            break
        out.append(ep.first(n - total))
        total += out[-1].steps
    return out
