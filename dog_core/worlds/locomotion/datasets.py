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

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.base import ASSETS
from dog_core.worlds.locomotion.ars import LinearPolicy
from dog_core.worlds.locomotion.behaviour import Behaviour, Policy, replay_training
from dog_core.worlds.locomotion.env import VX
from dog_core.worlds.locomotion.rollouts import Episode, RolloutPool

ENV_ID = "Hopper-v5"
LEVELS = ("medium", "medium-replay", "expert", "medium-expert", "speeds", "gaits")
DEFAULT_POLICY_DIR = ASSETS / "policies" / "hopper"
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
    policy: Policy,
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
    if not isinstance(policy, LinearPolicy):  # SAC's actor: the policy as it is, with its noise
        if speed_biased or second is not None:
            raise DogError("speed-biased and two-gait levels record a linear (ARS) policy")
        return _record_episodes(lambda s: (policy, s, action_noise), pool, steps, rng, progress, desc)
    w, b = policy.affine()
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

    return _record_episodes(job, pool, steps, rng, progress, desc)


def _record_episodes(
    job: Callable[[int], tuple], pool: RolloutPool, steps: int, rng, progress: bool, desc: str
) -> list[Episode]:
    """Episodes of the pool's jobs (one per reset seed drawn from `rng`) until exactly `steps` steps."""
    episodes: list[Episode] = []
    total = 0
    bar = tqdm(total=steps, desc=desc, unit="step", unit_scale=True, disable=not progress)
    try:
        while total < steps:
            batch = max(1, min(16, pool.workers * 4))
            jobs = [job(int(s)) for s in rng.integers(0, 2**31 - 1, size=batch)]
            for ep in pool.run(jobs):
                if total >= steps:
                    break
                ep = ep.first(steps - total)
                episodes.append(ep)
                total += ep.steps
                bar.update(ep.steps)
    finally:
        bar.close()
    return episodes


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
    premade: dict[str, list[Episode]] | None = None,
) -> list[DatasetReport]:
    """Record and write the datasets `config.levels` asks for; checks every id is free first.
    `premade` holds a level's episodes already in hand (SAC's medium-replay, from the run itself)."""
    from dog_core.data.minari_writer import check_dataset_id_free

    for level in config.levels:
        check_dataset_id_free(config.dataset_id_for(level))
    learner, body = behaviour.training["config"], config.body
    src = behaviour.source()
    unit = "SAC step" if behaviour.is_sac else "iteration"
    made: dict[str, list[Episode]] = dict(premade or {})
    reports = []
    with RolloutPool(body.env_id, learner["max_episode_steps"], config.workers) as pool:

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
                    "medium": f"{config.steps} steps of the medium policy ({unit} {behaviour.medium_iteration})",
                    "expert": f"{config.steps} steps of the expert policy ({unit} {behaviour.expert_meta['iteration']})",
                    "medium-replay": (
                        f"SAC's replay buffer until the medium policy (its first {behaviour.medium_iteration:,} env steps)"
                        if behaviour.is_sac
                        else f"every training episode until the medium policy (iterations 0-{behaviour.medium_iteration - 1})"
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
                algorithm_name="sac-sb3-mlp" if behaviour.is_sac else "ars-v2t-linear",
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
