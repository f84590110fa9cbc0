"""Which sampled plan the agent follows: the lowest-energy plan among those it could follow.

Why: the energy ranks plans by how well they meet the goal, but two kinds of plan score well and
cannot be followed. A torn plan: guidance moves a plan's body while step 0 stays inpainted at the
measured state, so the plan can jump metres between two steps (across a wall it was told to
avoid); every plan point is then clear of the wall, the energy is low, and the executor, heading
for a waypoint on the far side, drives straight through. And a plan whose path (between its
points, too) crosses a region a term excludes (`GoalTerm.excludes`: avoid's region). Such plans
are passed over while any plan in the sample is free of both; where none is, the lowest-energy
plan is followed as before.
"""

from __future__ import annotations

import numpy as np
import torch

TEAR_FACTOR = 2.0
"""A plan is torn where one step moves a position dim more than this many times the fastest the
data moves it (the normaliser's velocity limit over one plan step)."""


def velocity_limits(normalizer, pairs: tuple[tuple[int, int], ...]) -> np.ndarray:
    """The largest |velocity| the data holds for each (position, velocity) pair's velocity dim."""
    lo, hi = np.asarray(normalizer.low, np.float64), np.asarray(normalizer.high, np.float64)
    return np.array([max(abs(lo[v]), abs(hi[v])) for _, v in pairs])


def torn(
    plans: torch.Tensor, pairs: tuple[tuple[int, int], ...], step_seconds: float, vmax: np.ndarray
) -> torch.Tensor:
    """Whether each plan [B, H, D] (physical) moves a position dim faster than `TEAR_FACTOR` x its
    velocity limit between two consecutive steps, [B] bool."""
    if not pairs or plans.shape[1] < 2:
        return torch.zeros(plans.shape[0], dtype=torch.bool, device=plans.device)
    pos = [p for p, _ in pairs]
    step = (plans[:, 1:, pos] - plans[:, :-1, pos]).abs()
    limit = torch.as_tensor(TEAR_FACTOR * vmax * step_seconds, dtype=plans.dtype, device=plans.device)
    return (step > limit).any(dim=(1, 2))


def choose(energy: np.ndarray, valid: np.ndarray, followable: np.ndarray) -> np.ndarray:
    """Per start [E]: the lowest-energy valid plan among the followable ones [E, N], or among all
    valid plans where none is followable."""
    ok = valid & followable
    pool = np.where(ok.any(axis=1, keepdims=True), ok, valid)
    return np.argmin(np.where(pool, energy, np.inf), axis=1)
