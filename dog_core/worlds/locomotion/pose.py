"""The hopper's body from a state: forward kinematics of Hopper-v5's capsules, for drawing.

A planned state has no forward position (Hopper-v5 leaves x out of its observation), so a plan's
x is its start's x plus the planned forward velocity integrated over the plan steps. Each capsule
(torso, thigh, leg, foot) becomes a segment between its two end-cap centres plus its radius, which
is what the playground and the recordings draw: the body, and the plan as a row of ghost poses.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.worlds.locomotion.env import POSE_DIMS, VX


def integrate_x(x0: float | np.ndarray, vx: np.ndarray, dt: float) -> np.ndarray:
    """Forward positions [..., H] from x0 and the velocities vx [..., H] (trapezoid rule, dt apart):
    the observation has no x, so plans and recordings integrate it (the env's vx is the torso's own,
    clipped only beyond 10 m/s)."""
    vx = np.asarray(vx, np.float64)
    steps = np.cumsum(0.5 * (vx[..., 1:] + vx[..., :-1]) * dt, axis=-1)
    return np.asarray(x0, np.float64)[..., None] + np.concatenate([np.zeros((*vx.shape[:-1], 1)), steps], axis=-1)


class HopperPoser:
    """Capsule segments of a planar body's model (the hopper's, HalfCheetah's, Walker2d's: qpos is
    x then the observation's first `pose_dims` entries) for any (x, state) pose."""

    def __init__(self, model: mujoco.MjModel, pose_dims: int = POSE_DIMS, vx: int = VX) -> None:
        self.model, self.pose_dims, self.vx = model, pose_dims, vx
        self.data = mujoco.MjData(model)
        self.geoms = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
        self.radii = model.geom_size[self.geoms, 0].astype(np.float32)
        self.half_lengths = model.geom_size[self.geoms, 1].astype(np.float64)
        self.names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in self.geoms]

    def segments(self, x: float, state: np.ndarray) -> np.ndarray:
        """[G, 2, 3] float32: each capsule's end-cap centres for qpos = (x, the state's pose dims)."""
        d = self.data
        d.qpos[0] = x
        d.qpos[1 : 1 + self.pose_dims] = state[: self.pose_dims]
        mujoco.mj_kinematics(self.model, d)
        pos = d.geom_xpos[self.geoms]
        axis = d.geom_xmat[self.geoms].reshape(-1, 3, 3)[:, :, 2] * self.half_lengths[:, None]
        return np.stack([pos - axis, pos + axis], axis=1).astype(np.float32)

    def plan_segments(self, x0: float, plan: np.ndarray, dt: float, every: int = 4) -> np.ndarray:
        """[P, G, 2, 3]: ghost poses of plan [H, D] (every `every`-th step after the start), with x
        integrated from the planned vx at `dt` seconds per plan step."""
        x = integrate_x(x0, plan[:, self.vx], dt)
        steps = range(every, len(plan), every)
        return (
            np.stack([self.segments(float(x[k]), plan[k]) for k in steps])
            if len(plan) > every
            else np.zeros((0, len(self.geoms), 2, 3), np.float32)
        )
