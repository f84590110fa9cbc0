"""A locomotion body's offline datasets, made the way D4RL made its ones, from a policy trained here.

D4RL trained one behaviour policy and recorded four datasets from it; the official ones cannot be
downloaded here, so this module does the same with ARS (`ars.py`) on a body (`DataBody`; the
hopper's levels below, HalfCheetah's and Walker2d's the first four):

- `expert`: episodes of the best evaluated ARS snapshot.
- `medium`: episodes of the snapshot (evaluated every 10 updates, before the expert's) whose return
  is closest to a third of the expert's (D4RL: a policy trained to about 1/3 of the expert's).
- `medium-replay`: every training episode (all 2N perturbed rollouts of each update) until that
  snapshot, i.e. what training saw until it reached medium (D4RL: the replay buffer up to then).
  It is re-recorded by replaying the training run's first updates from its seed: the run is
  deterministic, so this is the same data, costs only the steps to medium (a fraction of training)
  and also works from the shipped policy files; the replay checks it ends at the saved medium
  weights bit for bit and says so if not (another platform's floating point may diverge).
- `medium-expert`: the union of `medium` and `expert`.
- `speeds` (not one of D4RL's): the expert told a biased forward-speed reading, vx + delta(t),
  delta ramping between draws from U[0, 1] m/s every 200 steps (from 0 at the start). A higher
  reading slows the expert and it keeps its footing (delta 0.25 / 0.5 / 1.0: 1.63 / 1.23 / 0.60
  m/s against 2.24, measured), so guidance has speeds to choose from; the hopper's scenarios are
  trained on it (the D4RL levels' medium half falls, their expert has one gait: docs/hopper.md).
- `gaits` (not one of D4RL's): `speeds` with a second gait, the expert fine-tuned to run taller at
  the same speeds (`dog_core.worlds.locomotion.gaits`); each episode switches between the two policies
  every 250 steps, so height varies apart from speed. The hopper's scenarios are trained on it.

Episodes start from `env.reset(seed=...)` with seeds from `--seed`, end when the env ends them or
after 1000 steps; the last episode of `medium` and `expert` is cut to exactly `--steps` steps.
Rewards and terminations are the env's (usable for offline RL). The policy files (safetensors +
JSON, and `training.json`, the whole ARS run) live in `assets/policies/<body>/`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.base import ASSETS
from dog_core.worlds.locomotion.ars import ARSConfig, LinearPolicy, config_dict, config_from_dict, evaluate, train
from dog_core.worlds.locomotion.env import VX
from dog_core.worlds.locomotion.rollouts import Episode, RolloutPool

ENV_ID = "Hopper-v5"
LEVELS = ("medium", "medium-replay", "expert", "medium-expert", "speeds", "gaits")
DEFAULT_POLICY_DIR = ASSETS / "policies" / "hopper"
MEDIUM_FRACTION = 1 / 3
SPEEDS_MAX_BIAS = 1.0
"""m/s: the largest bias on the expert's forward-speed reading in `speeds` (1.0: ~0.6 m/s)."""
SPEEDS_SEGMENT = 200
"""Env steps over which the bias ramps from one drawn value to the next."""
GAIT_SEGMENT = 250
"""Env steps between the `gaits` level's draws of which policy runs (expert or tall, evenly)."""
# D4RL's reference returns for Hopper (random, expert), so normalised scores compare with D4RL's
D4RL_REF_MIN_SCORE = -20.272305
D4RL_REF_MAX_SCORE = 3234.3


@dataclass(frozen=True)
class DataBody:
    """Whose D4RL-style levels these are: the recording machinery here serves every locomotion body
    (the hopper, and `dog_core.worlds.locomotion`'s HalfCheetah and Walker2d)."""

    name: str
    """Names the dataset ids (`dog/<name>-<level>-v0`)."""
    env_id: str
    ref_min_score: float
    """D4RL's random and expert reference returns, for normalised scores."""
    ref_max_score: float
    levels: tuple[str, ...]


HOPPER_DATA = DataBody("hopper", ENV_ID, D4RL_REF_MIN_SCORE, D4RL_REF_MAX_SCORE, LEVELS)


def parse_levels(text: str, body: DataBody = HOPPER_DATA) -> tuple[str, ...]:
    """`all` or a comma-separated list of levels, in the canonical order; unknown ones are a DogError."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if parts == ["all"]:
        return body.levels
    bad = [p for p in parts if p not in body.levels]
    if bad or not parts:
        raise DogError(f"unknown {body.name} level {', '.join(bad) or text!r}; levels: {', '.join(body.levels)} or all")
    return tuple(lv for lv in body.levels if lv in parts)


def dataset_id_for(level: str, namespace: str = "dog", body: DataBody = HOPPER_DATA) -> str:
    return f"{namespace}/{body.name}-{level}-v0"


def level_of(dataset_id: str, body: DataBody = HOPPER_DATA) -> str | None:
    """The level whose data `dataset_id` names (`dataset_id_for`'s inverse), or None."""
    return next((lv for lv in body.levels if dataset_id == dataset_id_for(lv, body=body)), None)


# The behaviour policies


@dataclass
class Behaviour:
    """The expert and medium policies and the record of the ARS run they came from."""

    expert: LinearPolicy
    medium: LinearPolicy
    expert_meta: dict
    medium_meta: dict
    training: dict
    """ARS config, curve, every evaluated snapshot, the medium iteration and timings."""
    tall: LinearPolicy | None = None
    """The expert fine-tuned for a taller gait (`gaits`), where the policy dir holds one."""
    tall_meta: dict | None = None

    @property
    def medium_iteration(self) -> int:
        return int(self.medium_meta["iteration"])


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
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DogError(f"cannot create policy dir {out}: {e.strerror}") from None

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
    common = {"env_id": config.env_id, "seed": config.seed, "algorithm": "ARS V2-t (linear policy)"}
    expert_meta = {**common, "role": "expert", "iteration": best.iteration, "train_env_steps": best.env_steps}
    expert_meta["evaluation"] = expert_eval
    medium_meta = {**common, "role": "medium", "iteration": medium.iteration, "train_env_steps": medium.env_steps}
    medium_meta["evaluation"] = medium_eval
    medium_meta["target_return"] = target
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


def load_behaviour(directory: str | Path, scene: str = "hopper") -> Behaviour:
    """Read the files `train_behaviour` wrote; anything missing or corrupt is a one-line DogError."""
    d = Path(directory)
    if not d.is_dir():
        raise DogError(
            f"no behaviour policy at {d}; train one with `python -m dog_core generate --scene {scene} --policy-out {d}`"
        )
    expert, expert_meta = LinearPolicy.load(d / "expert")
    medium, medium_meta = LinearPolicy.load(d / "medium")
    path = d / "training.json"
    try:
        training = json.loads(path.read_text())
    except FileNotFoundError:
        raise DogError(f"policy dir {d} lacks training.json") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DogError(f"{path} is not valid JSON: {e}") from None
    if not isinstance(training, dict) or not isinstance(training.get("config"), dict):
        raise DogError(f"{path} does not hold an ARS config")
    if not isinstance(medium_meta.get("iteration"), int):
        raise DogError(f"{d / 'medium.json'} does not say at which iteration it was taken")
    config_from_dict(training["config"])  # validates it
    tall, tall_meta = LinearPolicy.load(d / "tall") if (d / "tall.json").exists() else (None, None)
    return Behaviour(expert, medium, expert_meta, medium_meta, training, tall, tall_meta)


# Recording


def speed_bias(seed: int, steps: int, max_bias: float = SPEEDS_MAX_BIAS, segment: int = SPEEDS_SEGMENT) -> np.ndarray:
    """[steps] the `speeds` level's bias on the forward-speed reading: 0 at the start, then linear
    ramps between values drawn from U[0, max_bias], one every `segment` steps."""
    rng = np.random.default_rng([int(seed), 11])
    knots = np.concatenate([[0.0], rng.uniform(0.0, max_bias, size=steps // segment + 1)])
    t = np.arange(steps)
    k, f = t // segment, (t % segment) / segment
    return knots[k] + (knots[k + 1] - knots[k]) * f


def gait_share(seed: int, steps: int, segment: int = GAIT_SEGMENT) -> np.ndarray:
    """[steps] 0 (expert) or 1 (tall) per step of a `gaits` episode: a fair draw every `segment` steps."""
    draws = np.random.default_rng([int(seed), 12]).integers(0, 2, size=steps // segment + 1)
    return np.repeat(draws.astype(np.float64), segment)[:steps]


def record(
    policy: LinearPolicy,
    pool: RolloutPool,
    steps: int,
    seed: int,
    action_noise: float = 0.0,
    progress: bool = True,
    desc: str = "record",
    speed_biased: bool = False,
    second: LinearPolicy | None = None,
) -> list[Episode]:
    """Episodes of `policy` until exactly `steps` steps (the last one cut, as a truncation); with
    `speed_biased`, each episode sees its own `speed_bias` added to its forward-speed reading; with
    `second`, each episode switches between the two policies as its `gait_share` draws."""
    rng = np.random.default_rng(seed)
    w, b = policy.affine()
    episodes: list[Episode] = []
    total = 0
    t_max = pool.runner.max_episode_steps

    w2, b2 = second.affine() if second is not None else (None, None)

    def job(s: int) -> tuple:
        if second is not None:
            share = gait_share(s, t_max)
            w_vx = (1 - share)[:, None] * w[:, VX] + share[:, None] * w2[:, VX]  # the running policy's
            offsets = speed_bias(s, t_max)[:, None] * w_vx if speed_biased else None
            return (w, b, s, action_noise, offsets, (w2, b2, share))
        if not speed_biased:
            return (w, b, s, action_noise)
        return (w, b, s, action_noise, np.outer(speed_bias(s, t_max), w[:, VX]))  # W (obs + delta e_vx)

    bar = tqdm(total=steps, desc=desc, unit="step", unit_scale=True, disable=not progress)
    try:
        while total < steps:
            batch = max(1, min(16, pool.workers * 4))
            jobs = [job(int(s)) for s in rng.integers(0, 2**31 - 1, size=batch)]
            for ep in pool.run(jobs):
                if total >= steps:
                    break
                ep = _cut(ep, steps - total)
                episodes.append(ep)
                total += ep.steps
                bar.update(ep.steps)
    finally:
        bar.close()
    return episodes


def _cut(ep: Episode, n: int) -> Episode:
    """The first n steps of an episode; a cut ends it with a truncation."""
    if ep.steps <= n:
        return ep
    trunc = ep.truncations[:n].copy()
    trunc[-1] = True
    term = ep.terminations[:n].copy()
    return Episode(ep.observations[: n + 1], ep.actions[:n], ep.rewards[:n], term, trunc, ep.seed)


def replay_training(behaviour: Behaviour, workers: int, progress: bool = True) -> tuple[list[Episode], bool]:
    """Every training episode up to the medium snapshot, by re-running ARS from its seed; and
    whether the re-run reached the saved medium weights exactly."""
    k = behaviour.medium_iteration
    if k <= 0:
        raise DogError("the medium snapshot is the untrained policy: no training episodes precede it (train longer)")
    config = config_from_dict({**behaviour.training["config"], "workers": workers})
    result = train(config, progress=progress, stop_at_iteration=k, record=True, evaluate_snapshots=False)
    m = behaviour.medium
    same = all(
        np.array_equal(a, b)
        for a, b in (
            (result.policy.weights, m.weights),
            (result.policy.obs_mean, m.obs_mean),
            (result.policy.obs_std, m.obs_std),
        )
    )
    return result.log, same


# Writing


def write_episodes(
    dataset_id: str, episodes: list[Episode], description: str, algorithm_name: str, body: DataBody = HOPPER_DATA
) -> None:
    """Write episodes (with the env's rewards, terminations and truncations) as a Minari dataset of
    the body's env; on any failure or Ctrl-C, remove what was written."""
    from minari.data_collector import EpisodeBuffer

    from dog_core.data.minari_writer import check_dataset_id_free, create_dataset_or_nothing

    check_dataset_id_free(dataset_id)
    if not episodes:
        raise DogError(f"no episodes to write to {dataset_id!r}")
    buffers = [
        EpisodeBuffer(
            id=k,
            seed=ep.seed,
            observations=ep.observations,
            actions=ep.actions,
            rewards=ep.rewards,
            terminations=ep.terminations,
            truncations=ep.truncations,
        )
        for k, ep in enumerate(episodes)
    ]
    create_dataset_or_nothing(
        dataset_id,
        buffers,
        env=body.env_id,
        eval_env=body.env_id,
        algorithm_name=algorithm_name,
        code_permalink="dog_core/worlds/locomotion/datasets.py",
        description=description,
        ref_min_score=body.ref_min_score,
        ref_max_score=body.ref_max_score,
    )


@dataclass(frozen=True)
class GenerateLevelsConfig:
    """Which of a locomotion body's datasets to write and how big."""

    levels: tuple[str, ...] = LEVELS
    steps: int = 200_000
    """Env steps in `medium`, `expert` and `speeds` (so `medium-expert` has twice as many); `medium-replay`
    holds whatever training ran until medium."""
    seed: int = 0
    """Seeds the episodes' reset states (and the action noise)."""
    action_noise: float = 0.0
    """Std of Gaussian noise on the policy's actions in `medium` and `expert` (0: the policy as is)."""
    workers: int = 1
    namespace: str = "dog"
    dataset_id: str | None = None
    """Overrides the id of the single level asked for."""
    body: DataBody = HOPPER_DATA

    def __post_init__(self) -> None:
        if self.steps <= 0:
            raise DogError(f"--steps must be a positive number of env steps, got {self.steps}")
        if not (self.action_noise >= 0 and np.isfinite(self.action_noise)):
            raise DogError(f"--action-noise must be a finite number >= 0, got {self.action_noise}")
        if self.dataset_id is not None and len(self.levels) != 1:
            raise DogError("--dataset-id names one dataset: give a single --level with it")
        if self.workers <= 0:
            raise DogError(f"--workers must be positive, got {self.workers}")

    def dataset_id_for(self, level: str) -> str:
        return self.dataset_id or dataset_id_for(level, self.namespace, self.body)


@dataclass
class DatasetReport:
    """One written dataset, for the CLI's summary."""

    level: str
    dataset_id: str
    episodes: int
    steps: int
    return_mean: float
    return_std: float
    seconds: float
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        text = (
            f"{self.dataset_id}: {self.episodes} episodes, {self.steps:,} steps, episode return "
            f"{self.return_mean:.0f} +- {self.return_std:.0f}, {self.seconds:.1f} s"
        )
        return text + "".join(f"; {n}" for n in self.notes)


def generate(
    config: GenerateLevelsConfig,
    behaviour: Behaviour,
    progress: bool = True,
    on_written: Callable[[DatasetReport], None] | None = None,
) -> list[DatasetReport]:
    """Record and write the datasets `config.levels` asks for; checks every id is free first."""
    from dog_core.data.minari_writer import check_dataset_id_free

    for level in config.levels:
        check_dataset_id_free(config.dataset_id_for(level))
    ars, body = behaviour.training["config"], config.body
    src = (
        f"ARS V2-t linear policy trained on {body.env_id} (seed {ars['seed']}, {ars['directions']} directions, "
        f"top {ars['top_directions']}, step {ars['step_size']}, noise {ars['noise']})"
    )
    made: dict[str, list[Episode]] = {}
    reports = []
    with RolloutPool(body.env_id, ars["max_episode_steps"], config.workers) as pool:

        def episodes_of(level: str) -> tuple[list[Episode], list[str]]:
            if level in made:
                return made[level], []
            if level == "medium-replay":
                eps, same = replay_training(behaviour, config.workers, progress)
                notes = [] if same else ["warning: the replayed run did not end at the saved medium weights"]
                return eps, notes
            policy = behaviour.medium if level == "medium" else behaviour.expert
            second = None
            if level == "gaits":
                second = behaviour.tall
                if second is None:
                    raise DogError(
                        "the behaviour policy dir lacks tall.safetensors/.json, which `gaits` records; "
                        "train one with `python -m dog_core generate --scene hopper --policy-out DIR`"
                    )
            seed = np.random.default_rng([config.seed, body.levels.index(level)]).integers(0, 2**31 - 1)
            biased = level in ("speeds", "gaits")
            eps = record(policy, pool, config.steps, int(seed), config.action_noise, progress, level, biased, second)
            made[level] = eps
            return eps, []

        for level in config.levels:
            t0 = time.perf_counter()
            if level == "medium-expert":
                (med, _), (exp, _) = episodes_of("medium"), episodes_of("expert")
                eps, notes = med + exp, []
                what = f"the union of {body.name}-medium and {body.name}-expert ({config.steps} steps each)"
            else:
                eps, notes = episodes_of(level)
                what = {
                    "medium": f"{config.steps} steps of the medium policy (iteration {behaviour.medium_iteration})",
                    "expert": f"{config.steps} steps of the expert policy (iteration {behaviour.expert_meta['iteration']})",
                    "medium-replay": (
                        f"every training episode until the medium policy (iterations 0-{behaviour.medium_iteration - 1})"
                    ),
                    "speeds": (
                        f"{config.steps} steps of the expert policy seeing its forward speed raised by a bias "
                        f"ramping between draws from U[0, {SPEEDS_MAX_BIAS:g}] m/s every {SPEEDS_SEGMENT} steps"
                    ),
                    "gaits": (
                        f"{config.steps} steps switching between the expert and its taller fine-tuning every "
                        f"{GAIT_SEGMENT} steps, both seeing the `speeds` level's bias on their forward speed"
                    ),
                }[level]
            noise = (
                f", action noise {config.action_noise}" if config.action_noise > 0 and level != "medium-replay" else ""
            )
            dataset_id = config.dataset_id_for(level)
            write_episodes(
                dataset_id,
                eps,
                description=f"{body.name} {level}: {what}{noise}; reset seeds from seed {config.seed}. Policy: {src}.",
                algorithm_name="ars-v2t-linear",
                body=body,
            )
            rets = np.array([e.ret for e in eps])
            reports.append(
                DatasetReport(
                    level=level,
                    dataset_id=dataset_id,
                    episodes=len(eps),
                    steps=int(sum(e.steps for e in eps)),
                    return_mean=float(rets.mean()),
                    return_std=float(rets.std()),
                    seconds=time.perf_counter() - t0,
                    notes=notes,
                )
            )
            if on_written is not None:
                on_written(reports[-1])
    return reports
