"""A second, taller gait for the hopper, and the `gaits` level that switches between it and the expert.

In `speeds` the torso's height follows the speed (its taller gaits are its faster ones, and its
high one-hop windows are braking moments), so a planner asked for height alone brakes and ends
lower: the data hold no gait that is taller at the same speed (docs/hopper.md, "The height goals").
Biasing the expert's other readings moves speed and height together. So this module makes one:
ARS fine-tunes the expert under the `speeds` level's ramping bias on its vx reading, scoring an
episode by its torso height above `HEIGHT_REF` and by how closely its speed (an EMA) follows the
expert's own speed under the same bias, measured first. The tall policy keeps the expert's
normalisation, and `gaits` episodes switch between the two policies every 250 steps,
so the data also hold the changes of gait a plan needs (`datasets.gait_share`).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.worlds.locomotion.ars import ARSConfig, LinearPolicy, Task, train
from dog_core.worlds.locomotion.datasets import speed_bias
from dog_core.worlds.locomotion.env import VX, Z
from dog_core.worlds.locomotion.rollouts import Episode, RolloutPool

HEIGHT_REF = 1.25
"""m: the torso height the height score counts from (about Hopper's standing height)."""
CALIBRATION_BIASES = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Fixed vx-reading biases at which the expert's own speed is measured: the speed targets."""


@dataclass(frozen=True)
class TallGaitConfig:
    """ARS fine-tuning of the expert for a taller torso at the expert's speeds."""

    iterations: int = 150
    """ARS updates (past ~150 the torso rose further but the switching episodes began to fall)."""
    height_weight: float = 20.0
    """Score per metre of torso height above `HEIGHT_REF`, per step."""
    speed_weight: float = 10.0
    """Score lost per (m/s)^2 of the speed EMA's distance from the expert's, per step."""
    speed_ema_steps: int = 50
    """The speed EMA's time constant, in env steps (a hop is ~30)."""
    settle_steps: int = 100
    """Steps from the start not scored for speed (the standing start accelerating)."""
    seed: int = 1
    """Seeds 0 and 1 were tried: 0's tall gait rose ~0.02 m at the expert's speeds, 1's ~0.04-0.1."""
    workers: int = 1

    def __post_init__(self) -> None:
        for name in ("iterations", "speed_ema_steps", "workers"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) <= 0:
                raise DogError(f"tall gait {name} must be a positive integer, got {getattr(self, name)!r}")
        for name in ("height_weight", "speed_weight"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise DogError(f"tall gait {name} must be a finite number >= 0, got {v!r}")


def _ema(x: np.ndarray, steps: int) -> np.ndarray:
    out, m = np.empty(len(x)), float(x[0]) if len(x) else 0.0
    for t, v in enumerate(x):
        m += (v - m) / steps
        out[t] = m
    return out


def at_fixed_biases(
    policy: LinearPolicy, pool: RolloutPool, biases, episodes: int, first_seed: int
) -> list[tuple[float, float, int]]:
    """Per vx-reading bias: the policy's mean speed and torso height past the start, and its falls,
    over `episodes` episodes from reset seeds `first_seed`, `first_seed` + 1, ..."""
    w, b = policy.affine()
    t_max = pool.runner.max_episode_steps
    out = []
    for bias in biases:
        off = np.tile(bias * w[:, VX], (t_max, 1))
        eps = pool.run([(w, b, first_seed + k, 0.0, off) for k in range(episodes)])
        vx = float(np.mean([e.observations[100:, VX].mean() for e in eps]))
        z = float(np.mean([e.observations[100:, Z].mean() for e in eps]))
        out.append((vx, z, int(sum(e.steps < t_max for e in eps))))
    return out


def expert_speeds(expert: LinearPolicy, pool: RolloutPool, episodes: int = 2) -> np.ndarray:
    """The expert's mean forward speed (past the start) under each of `CALIBRATION_BIASES`."""
    return np.array([vx for vx, _, _ in at_fixed_biases(expert, pool, CALIBRATION_BIASES, episodes, 900)])


def tall_gait_task(expert: LinearPolicy, targets: np.ndarray, config: TallGaitConfig, t_max: int) -> Task:
    """The ARS task: episodes under `speed_bias` ramps, scored by height and by speed tracking."""

    def job(w: np.ndarray, b: np.ndarray, seed: int) -> tuple:
        return (w, b, seed, 0.0, np.outer(speed_bias(seed, t_max), w[:, VX]))

    def score(ep: Episode) -> float:
        vx, z = ep.observations[1:, VX], ep.observations[1:, Z]
        target = np.interp(speed_bias(ep.seed, t_max)[: ep.steps], CALIBRATION_BIASES, targets)
        miss = ((_ema(vx, config.speed_ema_steps) - target)[config.settle_steps :] ** 2).sum()
        return float(ep.steps + config.height_weight * (z - HEIGHT_REF).sum() - config.speed_weight * miss)

    return Task(job=job, score=score, init=expert)


def train_tall_gait(expert: LinearPolicy, config: TallGaitConfig, out_stem: str | Path, progress: bool = True) -> dict:
    """Fine-tune the expert into the tall policy, write it to `out_stem` (.safetensors + .json), and
    return its record: the speed targets, the curve, and the tall and expert gaits measured."""
    t0 = time.perf_counter()
    with RolloutPool("Hopper-v5", 1000, config.workers) as pool:
        targets = expert_speeds(expert, pool)
    ars = ARSConfig(iterations=config.iterations, seed=config.seed, workers=config.workers, eval_every=50)
    task = tall_gait_task(expert, targets, config, ars.max_episode_steps)
    result = train(ars, progress=progress, task=task)
    tall = result.policy
    with RolloutPool("Hopper-v5", 1000, config.workers) as pool:
        gaits = {name: measure_gait(p, pool) for name, p in (("expert", expert), ("tall", tall))}
    record = {
        "role": "tall",
        "algorithm": "ARS V2-t fine-tuning of the expert (dog_core/worlds/locomotion/gaits.py)",
        "config": asdict(config),
        "speed_targets": dict(zip(map(str, CALIBRATION_BIASES), targets.tolist(), strict=True)),
        "gaits": gaits,
        "curve": [s.eval_mean for s in result.snapshots],
        "wall_s": time.perf_counter() - t0,
    }
    tall.save(out_stem, record)
    if progress:
        tqdm.write(json.dumps(gaits))
    return record


def measure_gait(policy: LinearPolicy, pool: RolloutPool, episodes: int = 4) -> dict:
    """Per vx-reading bias: the policy's mean speed and torso height past the start, and its falls."""
    biases = (0.0, 0.5, 1.0)
    rows = at_fixed_biases(policy, pool, biases, episodes, 700)
    return {f"bias {b:g}": {"vx": vx, "z": z, "falls": f} for b, (vx, z, f) in zip(biases, rows, strict=True)}
