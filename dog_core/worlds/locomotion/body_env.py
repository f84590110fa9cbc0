"""Gymnasium's Walker2d-v5 and HalfCheetah-v5 stepped on MuJoCo directly, as `hopper_step` does for
the hopper: the same physics call, observation, reward and health test as the env's `step`, in the
same arithmetic and order (so the floats are the same, which tests check), without the wrappers,
the info dict and `mj_rnePostConstraint`, whose outputs these bodies never read. Only valid for the
envs' default parameters, which `is_default_walker2d_v5` / `is_default_halfcheetah_v5` check."""

from __future__ import annotations

import mujoco
import numpy as np


def is_default_walker2d_v5(u) -> bool:
    try:
        from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
    except ImportError:
        return False
    return (
        type(u) is Walker2dEnv
        and u.frame_skip == 4
        and u._forward_reward_weight == 1.0
        and u._ctrl_cost_weight == 1e-3
        and u._healthy_reward == 1.0
        and u._terminate_when_unhealthy
        and tuple(u._healthy_z_range) == (0.8, 2.0)
        and tuple(u._healthy_angle_range) == (-1.0, 1.0)
        and u._exclude_current_positions_from_observation
    )


def is_default_halfcheetah_v5(u) -> bool:
    try:
        from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    except ImportError:
        return False
    return (
        type(u) is HalfCheetahEnv
        and u.frame_skip == 5
        and u._forward_reward_weight == 1.0
        and u._ctrl_cost_weight == 0.1
        and u._exclude_current_positions_from_observation
    )


def walker2d_step(model, data, action: np.ndarray, nstep: int, dt: float, obs_out: np.ndarray) -> tuple[float, bool]:
    """One Walker2d-v5 env step on `data`: writes the observation (qpos[1:], qvel clipped to +-10)
    into `obs_out`; returns (reward, healthy)."""
    qpos, qvel = data.qpos, data.qvel
    x0 = qpos[0]
    data.ctrl[:] = action
    mujoco.mj_step(model, data, nstep)
    obs_out[:8] = qpos[1:]
    np.clip(qvel, -10.0, 10.0, out=obs_out[8:])
    healthy = bool(0.8 < qpos[1] < 2.0 and -1.0 < qpos[2] < 1.0)
    reward = (qpos[0] - x0) / dt + (1.0 if healthy else 0.0) - 1e-3 * np.sum(np.square(action))
    return float(reward), healthy


def halfcheetah_step(model, data, action: np.ndarray, nstep: int, dt: float, obs_out: np.ndarray) -> tuple[float, bool]:
    """One HalfCheetah-v5 env step on `data`: writes the observation (qpos[1:], qvel) into
    `obs_out`; returns (reward, True): the cheetah never terminates."""
    qpos, qvel = data.qpos, data.qvel
    x0 = qpos[0]
    data.ctrl[:] = action
    mujoco.mj_step(model, data, nstep)
    obs_out[:8] = qpos[1:]
    obs_out[8:] = qvel
    reward = (qpos[0] - x0) / dt - 0.1 * np.sum(np.square(action))
    return float(reward), True
