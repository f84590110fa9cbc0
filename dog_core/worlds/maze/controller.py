"""A hand-written controller for the point mass, to compare the learned executor with (`--method pd`)."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class PDController:
    """a = kp (p' - p) + kd (v' - v), clipped; D4RL's maze2d gains (10, 1) by default."""

    kp: float = 10.0
    kd: float = 1.0

    def act(self, state: torch.Tensor, waypoint: torch.Tensor) -> torch.Tensor:
        a = self.kp * (waypoint[..., :2] - state[..., :2]) + self.kd * (waypoint[..., 2:4] - state[..., 2:4])
        return a.clamp(-1.0, 1.0)
