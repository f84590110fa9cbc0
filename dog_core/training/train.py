"""Train the planner (temporal U-Net diffusion) and the executor (MLP) of one scene.

`python -m dog_core train --scene maze2d-open --dataset-id ID --out DIR` calls `train_scene`,
which fits the normaliser on the dataset, then trains each network with `train_loop`. The
default sizes are the shipped model's, chosen for a 2-core CPU (docs/maze.md: "The planner and the executor").
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from dog_core.data.loader import OfflineDataset
from dog_core.data.windows import ExecutorSamples, FlatEpisodes, PlannerWindows
from dog_core.errors import DogError
from dog_core.models.bc import BCConfig, BCNet
from dog_core.models.diffusion import DiffusionConfig, GaussianDiffusion
from dog_core.models.executor import ExecutorConfig, MLPExecutor
from dog_core.models.kinematics import KinematicConfig
from dog_core.models.normalizer import LimitsNormalizer
from dog_core.models.unet import TemporalUnet, UnetConfig
from dog_core.training.distributed import Placement
from dog_core.training.loop import LoopConfig, LoopResult, train_loop
from dog_core.worlds.base import Scene


@dataclass(frozen=True)
class PlannerTrainConfig:
    """The planner: network, schedule, plan shape and optimisation."""

    unet: UnetConfig = field(default_factory=lambda: UnetConfig(dim=16, dim_mults=(1, 2, 4)))
    diffusion: DiffusionConfig = field(default_factory=lambda: DiffusionConfig(n_steps=1000))
    horizon: int = 64
    """H: states per plan, plan step 0 being the current state."""
    stride: int = 2
    """k: env steps per plan step, so a plan looks (H - 1) * k env steps ahead."""
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(steps=12_000, batch_size=128, lr=3e-4, lr_final=3e-5))
    kinematic_features: bool = True
    """Feed the denoiser the noise-scaled kinematic residuals of its input (models/kinematics.py)."""

    def __post_init__(self) -> None:
        if self.horizon % self.unet.horizon_multiple or self.horizon < 2:
            raise DogError(f"horizon must be a multiple of {self.unet.horizon_multiple} and >= 2, got {self.horizon}")
        if self.stride < 1:
            raise DogError(f"stride must be >= 1, got {self.stride}")


@dataclass(frozen=True)
class ExecutorTrainConfig:
    """The executor: MLP sizes, T_a, and optimisation."""

    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(steps=20_000, batch_size=512, lr=1e-3, save_every=5000))


def _data_meta(scene: Scene, dataset: OfflineDataset, normalizer: LimitsNormalizer) -> dict:
    return {
        "scene": scene.name,
        "state_dims": list(scene.state_dims),
        "action_dims": list(scene.action_dims),
        "dataset_id": dataset.dataset_id,
        "dataset_steps": dataset.num_steps,
        "normalizer": normalizer.to_dict(),
    }


def _prepare(scene: Scene, dataset: OfflineDataset) -> tuple[FlatEpisodes, LimitsNormalizer]:
    """Check the dataset fits the scene; flatten it and fit the normaliser both networks share."""
    if dataset.state_dim != scene.state_dim:
        raise DogError(
            f"dataset {dataset.dataset_id!r} has {dataset.state_dim}-dim states; scene {scene.name!r} "
            f"expects {scene.state_dim} ({', '.join(scene.state_dims)})"
        )
    flat = FlatEpisodes.from_dataset(dataset)
    return flat, LimitsNormalizer.fit(flat.states)


def train_planner(
    scene: Scene,
    dataset: OfflineDataset,
    config: PlannerTrainConfig,
    out_dir: str | Path,
    progress: bool = True,
    placement: Placement | None = None,
) -> LoopResult:
    """Fit the normaliser, then train the diffusion planner on windows of the dataset."""
    placement = placement or Placement()
    flat, normalizer = _prepare(scene, dataset)
    windows = PlannerWindows(flat, config.horizon, config.stride)
    torch.manual_seed(config.loop.seed)
    kinematics = None
    unet = config.unet
    if config.kinematic_features:
        kinematics = KinematicConfig.for_dims(
            scene.state_dims, normalizer, config.stride, scene.dt, scene.kinematic_positions
        )
    diffusion = GaussianDiffusion(config.diffusion, kinematics)
    unet = replace(unet, extra_inputs=diffusion.extra_inputs())
    model = TemporalUnet(unet)
    states = normalizer.normalize(torch.from_numpy(flat.states))

    states, diffusion = states.to(placement.device), diffusion.to(placement.device)

    def loss_fn(net, rng: np.random.Generator, gen: torch.Generator, rows: slice) -> torch.Tensor:
        which = rng.integers(len(windows), size=config.loop.batch_size)
        x0 = states[torch.from_numpy(windows.indices(which)).to(placement.device)]
        return diffusion.loss(net, x0, generator=gen, rows=rows)

    meta = {
        "kind": "planner",
        **_data_meta(scene, dataset, normalizer),
        "unet": unet.to_dict(),
        "kinematics": kinematics.to_dict() if kinematics is not None else None,
        "diffusion": config.diffusion.to_dict(),
        "dt": scene.dt,
        "horizon": config.horizon,
        "stride": config.stride,
        "seed": config.loop.seed,
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    return train_loop(model, loss_fn, config.loop, out_dir, "planner", meta, progress=progress, placement=placement)


def has_kinematic_pairs(scene: Scene) -> bool:
    """Whether the scene's state has (q, vq) pairs for the kinematic residuals (the door's has none)."""
    named = scene.kinematic_positions
    return any(f"v{d}" in scene.state_dims and (named is None or d in named) for d in scene.state_dims)


def scene_defaults(scene: Scene) -> tuple[PlannerTrainConfig, ExecutorTrainConfig]:
    """The default configs with the scene's plan shape, T_a and network sizes."""
    planner = PlannerTrainConfig(
        horizon=scene.plan_horizon,
        stride=scene.plan_stride,
        diffusion=DiffusionConfig(
            n_steps=scene.diffusion_steps, predict=scene.predict, known_prefix=scene.known_prefix
        ),
    )
    p_steps, e_steps = scene.train_steps
    planner = replace(
        planner,
        unet=replace(planner.unet, state_dim=scene.state_dim),
        loop=replace(planner.loop, steps=p_steps),
        kinematic_features=has_kinematic_pairs(scene),
    )
    ex = ExecutorConfig(
        state_dim=scene.state_dim, action_dim=len(scene.action_dims), max_delta=scene.executor_max_delta
    )
    executor = ExecutorTrainConfig(executor=ex)
    return planner, replace(executor, loop=replace(executor.loop, steps=e_steps))


def train_executor(
    scene: Scene,
    dataset: OfflineDataset,
    config: ExecutorTrainConfig,
    out_dir: str | Path,
    progress: bool = True,
    placement: Placement | None = None,
) -> LoopResult:
    """Train the HER-style executor on (s, a, s') pairs with Δ ~ Uniform(1..T_a)."""
    placement = placement or Placement()
    flat, normalizer = _prepare(scene, dataset)
    ex = config.executor
    if ex.state_dim != scene.state_dim or ex.action_dim != len(scene.action_dims):
        raise DogError(f"executor sizes {ex.state_dim}/{ex.action_dim} do not fit scene {scene.name!r}")
    pairs = ExecutorSamples(flat, ex.max_delta)
    torch.manual_seed(config.loop.seed)
    model = MLPExecutor(ex)

    def loss_fn(net, rng: np.random.Generator, gen: torch.Generator, rows: slice) -> torch.Tensor:
        drawn = pairs.sample(config.loop.batch_size, rng)
        s, a, s_next = (torch.from_numpy(v[rows]).to(placement.device) for v in drawn[:3])
        return (net(normalizer.normalize(s), normalizer.normalize(s_next)) - a).pow(2).mean()

    meta = {
        "kind": "executor",
        **_data_meta(scene, dataset, normalizer),
        "executor": ex.to_dict(),
        "reach": pairs.reach().tolist(),
        "seed": config.loop.seed,
    }
    return train_loop(model, loss_fn, config.loop, out_dir, "executor", meta, progress=progress, placement=placement)


@dataclass(frozen=True)
class BCTrainConfig:
    """The behaviour-cloning baseline: MLP sizes and optimisation."""

    bc: BCConfig = field(default_factory=BCConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(steps=20_000, batch_size=256, lr=1e-3, save_every=5000))


def train_bc(
    scene: Scene,
    dataset: OfflineDataset,
    config: BCTrainConfig,
    out_dir: str | Path,
    progress: bool = True,
    placement: Placement | None = None,
) -> LoopResult:
    """Regress the dataset's actions on its states (the reward table's baseline)."""
    placement = placement or Placement()
    flat, normalizer = _prepare(scene, dataset)
    cfg = replace(config.bc, state_dim=scene.state_dim, action_dim=len(scene.action_dims))
    pairs = ExecutorSamples(flat, 1)  # only its states that have an action are used
    states = normalizer.normalize(torch.from_numpy(flat.states))
    actions = torch.from_numpy(flat.actions)
    torch.manual_seed(config.loop.seed)
    model = BCNet(cfg)

    states, actions = states.to(placement.device), actions.to(placement.device)

    def loss_fn(net, rng: np.random.Generator, gen: torch.Generator, rows: slice) -> torch.Tensor:
        idx = torch.from_numpy(pairs.sources[rng.integers(len(pairs.sources), size=config.loop.batch_size)][rows])
        idx = idx.to(placement.device)
        return (net(states[idx]) - actions[idx]).pow(2).mean()

    meta = {"kind": "bc", **_data_meta(scene, dataset, normalizer), "bc": cfg.to_dict(), "seed": config.loop.seed}
    return train_loop(model, loss_fn, config.loop, out_dir, "bc", meta, progress=progress, placement=placement)
