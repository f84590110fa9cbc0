"""Per-dimension limits normalisation: each state dim mapped from its dataset [min, max] to [-1, 1].

Fitted once on the dataset and stored in the checkpoint's JSON, so a loaded model always sees the
units it was trained in, and goals can be written in physical units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dog_core.errors import DogError


@dataclass(frozen=True)
class LimitsNormalizer:
    """x_norm = 2 (x - low) / (high - low) - 1, per dim."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.low) != len(self.high):
            raise DogError("normaliser low and high differ in length")
        for lo, hi in zip(self.low, self.high):
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise DogError(f"normaliser limits must be finite with high > low, got [{lo}, {hi}]")

    @classmethod
    def fit(cls, states: np.ndarray, eps: float = 1e-6) -> LimitsNormalizer:
        lo = states.min(axis=0).astype(np.float64)
        hi = states.max(axis=0).astype(np.float64)
        hi = np.maximum(hi, lo + eps)
        return cls(low=tuple(float(v) for v in lo), high=tuple(float(v) for v in hi))

    def _tensors(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lo = torch.tensor(self.low, dtype=like.dtype, device=like.device)
        hi = torch.tensor(self.high, dtype=like.dtype, device=like.device)
        return lo, hi

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        lo, hi = self._tensors(x)
        return 2 * (x - lo) / (hi - lo) - 1

    def unnormalize(self, x: torch.Tensor) -> torch.Tensor:
        lo, hi = self._tensors(x)
        return (x + 1) * (hi - lo) / 2 + lo

    def to_dict(self) -> dict:
        return {"low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, d: dict) -> LimitsNormalizer:
        return cls(low=tuple(float(v) for v in d["low"]), high=tuple(float(v) for v in d["high"]))
