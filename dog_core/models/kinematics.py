"""Noise-scaled kinematic residuals: extra input channels that show the denoiser how far a noisy
plan is from obeying p_{i+1} - p_i = (v_i + v_{i+1}) / 2 * k * dt.

Why: at the lowest noise levels the denoiser must find noise of a few millimetres against plans
that move centimetres per step, which needs an output gain of 1/sigma (about 160 at sigma 0.006).
A small U-Net does not learn that gain well: the shipped dim-16 model removed only half of the
constraint-breaking noise at its last step, leaving plans ~5x less consistent than the data. The
residual divided by the current sigma is O(1) at every noise level, so the network only has to
pass it through. It is computed from x_t and the schedule, so the model still sees nothing but
the noisy plan and the step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from dog_core.errors import DogError
from dog_core.models.normalizer import LimitsNormalizer

DT = 0.01
"""The maze's env step in seconds (scenes carry their own: `Scene.dt`)."""


@dataclass(frozen=True)
class KinematicConfig:
    """Which state dims are a position and its velocity, and the normaliser's scales for them."""

    pairs: tuple[tuple[int, int], ...]
    """(position dim, velocity dim) index pairs."""
    step_seconds: float
    """Time between plan steps: stride * dt."""
    pos_half_range: tuple[float, ...]
    vel_half_range: tuple[float, ...]
    vel_mid: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "pairs", tuple((int(p), int(v)) for p, v in self.pairs))
        n = len(self.pairs)
        if not n or not (len(self.pos_half_range) == len(self.vel_half_range) == len(self.vel_mid) == n):
            raise DogError(f"kinematic features need one scale per (position, velocity) pair: {self}")
        if not self.step_seconds > 0:
            raise DogError(f"kinematic features need step_seconds > 0, got {self.step_seconds}")

    @classmethod
    def for_dims(
        cls,
        dims: tuple[str, ...],
        normalizer: LimitsNormalizer,
        stride: int,
        dt: float = DT,
        positions: tuple[str, ...] | None = None,
    ) -> KinematicConfig:
        """Pair every dim `q` with `vq` where both exist (x with vx, y with vy), or only the `positions` named."""
        pairs = tuple(
            (dims.index(d), dims.index(f"v{d}"))
            for d in dims
            if f"v{d}" in dims and (positions is None or d in positions)
        )
        if not pairs:
            raise DogError(f"no (q, vq) position/velocity pairs among the state dims {dims}")
        lo, hi = normalizer.low, normalizer.high
        return cls(
            pairs=pairs,
            step_seconds=stride * dt,
            pos_half_range=tuple((hi[p] - lo[p]) / 2 for p, _ in pairs),
            vel_half_range=tuple((hi[v] - lo[v]) / 2 for _, v in pairs),
            vel_mid=tuple((hi[v] + lo[v]) / 2 for _, v in pairs),
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> KinematicConfig:
        return cls(
            pairs=tuple(tuple(p) for p in d["pairs"]),
            step_seconds=float(d["step_seconds"]),
            pos_half_range=tuple(d["pos_half_range"]),
            vel_half_range=tuple(d["vel_half_range"]),
            vel_mid=tuple(d["vel_mid"]),
        )


def kinematic_residuals(x: torch.Tensor, sigma: torch.Tensor, cfg: KinematicConfig) -> torch.Tensor:
    """[B, H, P]: per pair, (Δp - mean v * k dt) in normalised position units over sigma; 0 at the end."""
    p_idx = [p for p, _ in cfg.pairs]
    v_idx = [v for _, v in cfg.pairs]
    pos_half = torch.tensor(cfg.pos_half_range, dtype=x.dtype, device=x.device)
    vel_half = torch.tensor(cfg.vel_half_range, dtype=x.dtype, device=x.device)
    vel_mid = torch.tensor(cfg.vel_mid, dtype=x.dtype, device=x.device)
    p = x[..., p_idx]
    v = x[..., v_idx] * vel_half + vel_mid  # physical velocity
    dp = p[:, 1:] - p[:, :-1]  # normalised position units
    implied = 0.5 * (v[:, 1:] + v[:, :-1]) * cfg.step_seconds / pos_half
    r = (dp - implied) / sigma.reshape(-1, 1, 1)
    return torch.cat([r, torch.zeros_like(r[:, :1])], dim=1).clamp(-30.0, 30.0)
