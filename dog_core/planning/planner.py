"""A trained diffusion planner: load it from a checkpoint, sample plan distributions in physical units.

`DiffusionPlanner.load(dir)` reads `planner.safetensors/.json`; `sample(start, n)` returns
[n, H, D] plans whose step 0 is the start state, plan step i lying i * stride env steps ahead.
Unguided here; guided sampling builds on the same pieces.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.models.checkpoint import load_checkpoint, load_into
from dog_core.models.diffusion import DiffusionConfig, GaussianDiffusion
from dog_core.models.kinematics import KinematicConfig
from dog_core.models.normalizer import LimitsNormalizer
from dog_core.models.unet import TemporalUnet, UnetConfig

TRAIN_HINT = "python -m dog_core train --scene {scene} --dataset-id {dataset} --out {out}"


@dataclass
class DiffusionPlanner:
    """The U-Net (EMA weights), its schedule, normaliser and plan shape."""

    model: TemporalUnet
    diffusion: GaussianDiffusion
    normalizer: LimitsNormalizer
    horizon: int
    stride: int
    state_dims: tuple[str, ...]
    meta: dict

    @classmethod
    def load(cls, directory: str | Path, hint: str = "", device: torch.device | str | None = None) -> DiffusionPlanner:
        """The planner in `directory`, its network and schedule on `device` (None: the CPU)."""
        tensors, meta = load_checkpoint(directory, "planner", hint=hint)
        path = Path(directory) / "planner.safetensors"
        if meta.get("kind") != "planner":
            raise DogError(
                f"{Path(directory) / 'planner.json'} is not a planner checkpoint (kind={meta.get('kind')!r})"
            )
        try:
            unet = UnetConfig(**{**meta["unet"], "dim_mults": tuple(meta["unet"]["dim_mults"])})
            diffusion = DiffusionConfig(**meta["diffusion"])
            kinematics = KinematicConfig.from_dict(meta["kinematics"]) if meta.get("kinematics") else None
            normalizer = LimitsNormalizer.from_dict(meta["normalizer"])
            horizon, stride, dims = int(meta["horizon"]), int(meta["stride"]), tuple(meta["state_dims"])
        except (KeyError, TypeError, ValueError) as e:
            raise DogError(f"{Path(directory) / 'planner.json'} is missing or has a bad field: {e}") from None
        model = TemporalUnet(unet)
        load_into(model, tensors, path)
        model.eval()
        for p in model.parameters():
            p.requires_grad_(False)
        planner = cls(model, GaussianDiffusion(diffusion, kinematics), normalizer, horizon, stride, dims, meta)
        return planner.to(device or "cpu")

    def to(self, device: torch.device | str) -> DiffusionPlanner:
        """Move the network and the schedule's buffers to `device` (in place); returns self."""
        self.model.to(device)
        self.diffusion.to(device)
        return self

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @property
    def checkpoint_id(self) -> str:
        """Which weights these are: scene, training steps and the weights' SHA-256 prefix."""
        m = self.meta
        return f"{m.get('scene', '?')}/planner@{m.get('train_steps', '?')}:{str(m.get('weights_sha256', ''))[:12]}"

    @property
    def state_dim(self) -> int:
        return len(self.state_dims)

    def sample(
        self,
        start: Sequence[float] | np.ndarray,
        n_samples: int = 64,
        seed: int | None = 0,
        method: str = "ddpm",
        steps: int | None = None,
    ) -> np.ndarray:
        """`n_samples` plans [n, H, D] from one start state (a full state, or a position with zero velocity)."""
        if n_samples < 1:
            raise DogError(f"number of samples must be >= 1, got {n_samples}")
        s = np.asarray(start, dtype=np.float32).reshape(-1)
        if s.shape[0] == 2 and self.state_dim == 4:
            s = np.concatenate([s, np.zeros(2, np.float32)])
        if s.shape[0] != self.state_dim or not np.isfinite(s).all():
            raise DogError(
                f"start must be {self.state_dim} finite numbers ({', '.join(self.state_dims)}), got {list(start)}"
            )
        gen = torch.Generator().manual_seed(seed) if seed is not None else None
        cond = self.normalizer.normalize(torch.from_numpy(s).to(self.device)).expand(n_samples, -1).clone()
        x = self.diffusion.sample(self.model, cond, self.horizon, method=method, steps=steps, generator=gen)
        plans = self.normalizer.unnormalize(x).cpu().numpy()
        plans[:, 0] = s  # exact, not up to float round-off of the normaliser
        return plans
