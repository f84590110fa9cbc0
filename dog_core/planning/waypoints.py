"""The waypoints the executor is handed: the chosen plan, its velocities made to agree with its path.

Why: guidance moves a plan's positions (every maze goal acts on x, y) within a few reverse steps,
faster than the denoiser brings the velocity channels along, so a guided plan can bend round an
obstacle while its velocities still say "straight on". The executor was trained on consistent
(s, s') pairs; handed such a waypoint it follows the velocity and hits the obstacle. Blending in
the velocity the plan's own positions imply (a central difference over the plan steps) makes the
waypoint say where the plan actually goes. Measured on zero-shot (40-60 closed-loop episodes,
DDIM 10): obstacle contact 35% with the plan's velocities, 17% with the half blend, 3% with
the positions' alone; hybrid contact 2% / 0% / 7%. `AgentConfig.path_velocity` sets the blend.

Held dims (`AgentConfig.held_dims`; a hopper scenario's `held_dims`) are handed to the executor at
the state's own value: dims the plan says but no action sets directly. The hopper's forward speed
vx: a plan guided towards speed asks the torso to speed up in flight, which no action can do;
asked anyway, the executor swung the thigh forward past anything in the data and the hopper landed
on a bent knee (every fall of faster replanning every 2 steps: 5 of 20 episodes). Held, the plan's
poses still carry its speed: 1.97 m/s, none of 20 falling (docs/hopper.md).
"""

from __future__ import annotations

import numpy as np

from dog_core.models.kinematics import DT
from dog_core.planning.planner import DiffusionPlanner


def position_velocity_pairs(planner: DiffusionPlanner) -> tuple[tuple[tuple[int, int], ...], float]:
    """(position dim, velocity dim) pairs of the planner's state and the seconds between plan steps."""
    kin = planner.diffusion.kinematics
    if kin is not None:
        return kin.pairs, kin.step_seconds
    dims = planner.state_dims
    pairs = tuple((dims.index(d), dims.index(f"v{d}")) for d in dims if f"v{d}" in dims)
    return pairs, planner.stride * DT


def held_waypoints(waypoints: np.ndarray, states: np.ndarray, dims: tuple[int, ...]) -> np.ndarray:
    """Waypoints [..., D] with `dims` set to the states' [..., D] own values (no copy if none)."""
    if not dims:
        return waypoints
    out = np.array(waypoints, copy=True)
    out[..., list(dims)] = states[..., list(dims)]
    return out


def with_path_velocities(
    plans: np.ndarray, pairs: tuple[tuple[int, int], ...], step_seconds: float, blend: float
) -> np.ndarray:
    """Plans [..., H, D] whose velocity dims are (1 - blend) * their own + blend * the central
    difference of their positions (one-sided at the last step); step 0, the measured start, stays."""
    if blend == 0.0 or not pairs or plans.shape[-2] < 2:
        return plans
    out = np.array(plans, dtype=np.float32, copy=True)
    for p, v in pairs:
        q = plans[..., p]
        implied = np.empty_like(q)
        implied[..., 1:-1] = (q[..., 2:] - q[..., :-2]) / (2 * step_seconds)
        implied[..., -1] = (q[..., -1] - q[..., -2]) / step_seconds
        out[..., 1:, v] = (1 - blend) * plans[..., 1:, v] + blend * implied[..., 1:]
    return out
