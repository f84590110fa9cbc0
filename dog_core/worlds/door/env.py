"""Gymnasium-robotics' AdroitHandDoor-v1 stepped on MuJoCo directly, and what its observation holds.

Why direct: the agent steps many episodes in lockstep, each with its own door position, on one
model (`DoorEpisodes`); `AdroitHandDoorEnv.step` is `ctrl = act_mean + a * act_rng`, five
`mj_step`s and `_get_obs`, which `door_step` repeats in the same order, giving the same floats
(tested against `env.step`). The env's dense reward in gymnasium-robotics 1.3.0-1.4.2 adds
+0.1 |palm - handle| where D4RL's subtracts it, so `door_reward` recomputes D4RL's from the
observation and the project never reads the env's.
"""

from __future__ import annotations

import contextlib
import io
import warnings

import mujoco
import numpy as np

ENV_ID = "AdroitHandDoor-v1"
ARM_JOINTS = ("arrx", "arry", "arrz", "wrj1", "wrj0")
"""The forearm's pitch (about world -x), yaw (about +z) and roll (about its own axis, +y towards the
door), then the wrist's two joints; the forearm's slide towards the door (ARTz, along +y) is
actuated but left out of the observation, as in D4RL."""
FINGER_JOINTS = (
    *(f"ffj{i}" for i in (3, 2, 1, 0)),
    *(f"mfj{i}" for i in (3, 2, 1, 0)),
    *(f"rfj{i}" for i in (3, 2, 1, 0)),
    *(f"lfj{i}" for i in (4, 3, 2, 1, 0)),
    *(f"thj{i}" for i in (4, 3, 2, 1, 0)),
)
STATE_DIMS = (
    *ARM_JOINTS,
    *FINGER_JOINTS,
    "latch",
    "hinge",
    "palm_x",
    "palm_y",
    "palm_z",
    "handle_x",
    "handle_y",
    "handle_z",
    "gap_x",
    "gap_y",
    "gap_z",
    "open_flag",
)
"""The env's 39 observations by name: qpos[1:28] (joint angles, rad), the latch and door hinge
angles (rad), the palm's and the handle's positions (m), palm minus handle (m), and +1 once the
hinge passes 1.0 rad (else -1)."""
ACTION_DIMS = ("artz", *ARM_JOINTS, *FINGER_JOINTS)
"""Position targets, each in [-1, 1] over its joint's range: the forearm slide first."""
HINGE, LATCH = STATE_DIMS.index("hinge"), STATE_DIMS.index("latch")
PALM, HANDLE, GAP = (STATE_DIMS.index(n) for n in ("palm_x", "handle_x", "gap_x"))
OPEN_AT = 1.35
"""Hinge angle (rad) at which D4RL counts the door open (the env's `success`)."""
HINGE_MAX = 1.57
D4RL_DOOR_RANDOM = -56.512833
D4RL_DOOR_EXPERT = 2880.569
"""D4RL's door-v1 reference returns (its `REF_MIN_SCORE`, `REF_MAX_SCORE`)."""


def make_door_env(**kwargs):
    """`gym.make("AdroitHandDoor-v1")`, without the import-time warning about its reward (the project
    computes D4RL's reward itself)."""
    import gymnasium as gym

    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        import gymnasium_robotics  # prints a notice on the dense reward to stderr when imported

        gym.register_envs(gymnasium_robotics)
        return gym.make(ENV_ID, **kwargs)


def observe(u, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
    """The env's `_get_obs` of `data` into `out` [39] (`u`: the unwrapped env, for its site ids)."""
    qpos = data.qpos
    palm, handle = data.site_xpos[u.grasp_site_id], data.site_xpos[u.handle_site_id]
    hinge = qpos[u.door_hinge_addrs]
    out[:27] = qpos[1:-2]
    out[LATCH] = qpos[-1]
    out[HINGE] = hinge
    out[PALM : PALM + 3] = palm
    out[HANDLE : HANDLE + 3] = handle
    out[GAP : GAP + 3] = palm - handle
    out[-1] = 1.0 if hinge > 1.0 else -1.0
    return out


def door_step(u, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray, obs_out: np.ndarray) -> float:
    """One AdroitHandDoor-v1 step of `data` (the door body already placed in `model`), in the env's
    arithmetic and order; writes the observation into `obs_out` and returns D4RL's dense reward."""
    data.ctrl[:] = u.act_mean + np.clip(action, -1.0, 1.0) * u.act_rng
    mujoco.mj_step(model, data, u.frame_skip)
    observe(u, data, obs_out)
    return door_reward(obs_out, data.qvel)


def door_reward(obs: np.ndarray, qvel: np.ndarray) -> float:
    """D4RL's door reward (`door_v0.py`): closer palm, hinge near 1.57, small velocities, bonuses."""
    hinge = float(obs[HINGE])
    reward = -0.1 * float(np.linalg.norm(obs[GAP : GAP + 3]))
    reward += -0.1 * (hinge - HINGE_MAX) ** 2 - 1e-5 * float(np.sum(np.square(qvel)))
    reward += 2.0 * (hinge > 0.2) + 8.0 * (hinge > 1.0) + 10.0 * (hinge > OPEN_AT)
    return reward
