"""The door's offline dataset, made here from the scripted behaviour policy (`expert.py`).

D4RL's door data (human demonstrations, and policies cloned from them) cannot be downloaded here,
so this module records the scripted phase controller instead, as the hopper's data came from a
policy trained here. Each episode draws what the hand does from `BEHAVIOURS` (open the door,
open it to a random angle and hold, open it and push it back, turn the handle only, reach and
stop, wander), so the goals have support: an opened door, every angle between, a door pushed
back closed and a closed door with the hand busy at it. Episodes are 200 steps from
`env.reset(seed=...)` (the door placed at random), with Gaussian noise on the actions. Rewards
are D4RL's dense door reward computed from the observation (`env.door_reward`), so the dataset
also suits offline RL.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.door.env import (
    D4RL_DOOR_EXPERT,
    D4RL_DOOR_RANDOM,
    ENV_ID,
    HINGE,
    STATE_DIMS,
    door_reward,
    make_door_env,
)
from dog_core.worlds.door.expert import DoorExpert
from dog_core.worlds.door.expert_kinematics import BEHAVIOURS, sample_plan

EPISODE_STEPS = 200

LEVELS = {"planner": ("dog/door-scripted-v0", 0.02), "executor": ("dog/door-scripted-noisy-v0", 0.1)}
"""`generate --scene door --level L`: (dataset id, action noise std) of the planner's data and the
executor's. The executor's is the same behaviours from the same resets with five times the noise:
at 0.02 the scripted actions are nearly a function of the state, and an inverse dynamics model
fitted to them follows the policy's habits rather than the waypoint (docs/door.md)."""


@dataclass(frozen=True)
class DoorGenerateConfig:
    """How much door data to record, and how."""

    steps: int = 300_000
    """Env steps in all (1500 episodes of 200)."""
    seed: int = 0
    """Seeds the episodes' reset states, their behaviours and the action noise."""
    action_noise: float = LEVELS["planner"][1]
    """Std of Gaussian noise added to the scripted actions (in the [-1, 1] action units), on top of
    the controller's own variability (its rates, grasp points, timing and OU noise on its targets)."""
    workers: int = field(default_factory=lambda: max(1, min(os.cpu_count() or 1, 8)))
    """Recording processes: the CPU count, at most 8."""
    dataset_id: str = LEVELS["planner"][0]

    def __post_init__(self) -> None:
        if self.steps < EPISODE_STEPS:
            raise DogError(f"--steps must be at least one door episode ({EPISODE_STEPS} steps), got {self.steps}")
        if not (self.action_noise >= 0 and np.isfinite(self.action_noise)):
            raise DogError(f"--action-noise must be a finite number >= 0, got {self.action_noise}")
        if self.workers <= 0:
            raise DogError(f"--workers must be positive, got {self.workers}")


def record_episode(seed: int, action_noise: float) -> dict:
    """One scripted episode from reset seed `seed`, its behaviour drawn from the same seed:
    observations [201, 39], actions [200, 28], D4RL's rewards [200], and which behaviour it ran.
    The env steps itself (the controller reads its state, `expert.py`)."""
    env = make_door_env()
    rng = np.random.default_rng(seed)
    obs0, _ = env.reset(seed=seed)
    expert = DoorExpert(env.unwrapped)
    plan = sample_plan(rng)
    expert.reset(obs0, rng, plan)
    obs = np.zeros((EPISODE_STEPS + 1, len(STATE_DIMS)))
    act = np.zeros((EPISODE_STEPS, env.action_space.shape[0]))
    rew = np.zeros(EPISODE_STEPS)
    obs[0] = obs0
    for t in range(EPISODE_STEPS):
        a = expert.act(obs[t])
        if action_noise > 0:
            a = a + rng.normal(0.0, action_noise, size=a.shape)
        act[t] = np.clip(a, -1.0, 1.0)
        obs[t + 1] = env.step(act[t])[0]
        rew[t] = door_reward(obs[t + 1], env.unwrapped.data.qvel)
    return {"seed": seed, "behaviour": plan["kind"], "observations": obs, "actions": act, "rewards": rew}


def episode_seeds(config: DoorGenerateConfig) -> np.ndarray:
    """The reset seed of each episode `config` records, in order (a seed names the same data later)."""
    return np.random.default_rng(config.seed).integers(0, 2**31 - 1, size=config.steps // EPISODE_STEPS)


def _job(args: tuple[int, float]) -> dict:
    return record_episode(*args)


def generate(config: DoorGenerateConfig, progress: bool = True) -> str:
    """Record `config.steps` steps of scripted episodes and write them as a Minari dataset; returns
    a one-line report."""
    from minari.data_collector import EpisodeBuffer

    from dog_core.data.minari_writer import check_dataset_id_free, create_dataset_or_nothing

    check_dataset_id_free(config.dataset_id)
    seeds = episode_seeds(config)
    n = len(seeds)
    jobs = [(int(s), config.action_noise) for s in seeds]
    t0 = time.time()
    episodes: list[dict] = []
    with tqdm(total=n * EPISODE_STEPS, desc="door", unit="step", unit_scale=True, disable=not progress) as bar:
        if config.workers == 1:
            results = map(_job, jobs)
            pool = None
        else:
            pool = mp.get_context("spawn").Pool(config.workers)
            results = pool.imap(_job, jobs, chunksize=4)
        try:
            for ep in results:
                episodes.append(ep)
                bar.update(EPISODE_STEPS)
        finally:
            if pool is not None:
                pool.terminate()
    buffers = []
    for k, ep in enumerate(episodes):
        trunc = np.zeros(EPISODE_STEPS, dtype=bool)
        trunc[-1] = True
        buffers.append(
            EpisodeBuffer(
                id=k,
                seed=ep["seed"],
                observations=ep["observations"].astype(np.float64),
                actions=ep["actions"].astype(np.float32),
                rewards=ep["rewards"],
                terminations=np.zeros(EPISODE_STEPS, dtype=bool),
                truncations=trunc,
            )
        )
    counts = {b: sum(ep["behaviour"] == b for ep in episodes) for b in BEHAVIOURS}
    ends = np.array([ep["observations"][-1, HINGE] for ep in episodes])
    description = (
        f"{n} episodes of {EPISODE_STEPS} steps of {ENV_ID} from a scripted phase controller "
        f"(dog_core/worlds/door/expert.py), behaviours {counts}, action noise std {config.action_noise:g}; "
        "rewards are D4RL's dense door reward computed from the observation."
    )
    create_dataset_or_nothing(
        config.dataset_id,
        buffers,
        env=make_door_env(),
        eval_env=ENV_ID,
        algorithm_name="scripted phase controller",
        code_permalink="dog_core/worlds/door/datasets.py",
        description=description,
        ref_min_score=D4RL_DOOR_RANDOM,
        ref_max_score=D4RL_DOOR_EXPERT,
    )
    share = ", ".join(f"{b} {c}" for b, c in counts.items())
    return (
        f"{config.dataset_id}: {n} episodes, {n * EPISODE_STEPS:,} steps ({share}); hinge at the end >= 1.35 "
        f"in {100 * np.mean(ends >= 1.35):.0f}%, <= 0.1 in {100 * np.mean(ends <= 0.1):.0f}%; {time.time() - t0:.0f} s"
    )
