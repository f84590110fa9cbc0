"""Gymnasium's Hopper-v5 stepped on MuJoCo directly: the data generator's and the agent's hot loop.

`HopperEnv.step` adds wrappers, an info dict and `mj_rnePostConstraint` (whose outputs Hopper never
reads) to one `mj_step`; stepping MuJoCo directly is 1.4x faster and gives the same floats (tested
against `env.step`). Only valid for the env's default parameters, which `is_default_hopper_v5` checks.
"""

from __future__ import annotations

import mujoco
import numpy as np

STATE_DIMS = ("z", "pitch", "thigh", "leg", "foot", "vx", "vz", "vpitch", "vthigh", "vleg", "vfoot")
"""Hopper-v5's observation: torso height and pitch, the three joint angles, then the torso's forward,
vertical and pitch velocities and the joints' velocities (velocities clipped to +-10 by the env)."""
ACTION_DIMS = ("thigh", "leg", "foot")
"""Torques on the thigh, leg and foot joints, each in [-1, 1]."""
Z, VX = STATE_DIMS.index("z"), STATE_DIMS.index("vx")
POSE_DIMS = STATE_DIMS.index("vx")
"""The observation's first POSE_DIMS entries are qpos[1:] (z, pitch and the joints; x is left out)."""


def is_default_hopper_v5(u) -> bool:
    """Whether `u` is gymnasium's HopperEnv v5 with the defaults `hopper_step` hard-codes."""
    try:
        from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    except ImportError:
        return False
    return (
        type(u) is HopperEnv
        and u.frame_skip == 4
        and u._forward_reward_weight == 1.0
        and u._ctrl_cost_weight == 1e-3
        and u._healthy_reward == 1.0
        and u._terminate_when_unhealthy
        and tuple(u._healthy_state_range) == (-100.0, 100.0)
        and tuple(u._healthy_z_range) == (0.7, float("inf"))
        and tuple(u._healthy_angle_range) == (-0.2, 0.2)
        and u._exclude_current_positions_from_observation
    )


def hopper_step(model, data, action: np.ndarray, nstep: int, dt: float, obs_out: np.ndarray) -> tuple[float, bool]:
    """One Hopper-v5 env step on `data`, in `HopperEnv.step`'s arithmetic and order: writes the
    observation (qpos[1:], qvel clipped to +-10) into `obs_out`; returns (reward, healthy)."""
    qpos, qvel = data.qpos, data.qvel
    x0 = qpos[0]
    data.ctrl[:] = action
    mujoco.mj_step(model, data, nstep)
    obs_out[:5] = qpos[1:]
    np.clip(qvel, -10.0, 10.0, out=obs_out[5:])
    healthy = bool(
        0.7 < qpos[1] and -0.2 < qpos[2] < 0.2 and np.abs(qpos[2:]).max() < 100.0 and np.abs(qvel).max() < 100.0
    )
    reward = (qpos[0] - x0) / dt + (1.0 if healthy else 0.0) - 1e-3 * np.sum(np.square(action))
    return float(reward), healthy
