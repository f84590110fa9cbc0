"""Executor tracking: drive MuJoCo along given waypoint sequences and measure how close it gets.

Each sequence starts from its own state 0; every waypoint gets `stride` env steps of the
executor's actions, closed loop from the state actually reached (errors are not reset). This is
how the agent will use the executor between plan steps, so it is the executor's quality number.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from dog_core.worlds.maze.env import PointMazeEnv


def track_waypoints(env: PointMazeEnv, waypoints: np.ndarray, stride: int, executor) -> np.ndarray:
    """Position error [B, H-1] at each waypoint of `waypoints` [B, H, 4], all driven in parallel."""
    datas = [mujoco.MjData(env.model) for _ in waypoints]
    for d, w in zip(datas, waypoints):
        d.qpos[:] = w[0, :2]
        d.qvel[:] = w[0, 2:4]
    own = env.data
    errors = np.empty((len(waypoints), waypoints.shape[1] - 1))
    try:
        for i in range(1, waypoints.shape[1]):
            target = torch.from_numpy(waypoints[:, i].astype(np.float32))
            for _ in range(stride):
                state = torch.tensor([[d.qpos[0], d.qpos[1], d.qvel[0], d.qvel[1]] for d in datas], dtype=torch.float32)
                actions = executor.act(state, target).numpy().astype(np.float64)
                for d, a in zip(datas, actions):
                    env.data = d
                    env.advance(float(a[0]), float(a[1]))
            pos = np.array([[d.qpos[0], d.qpos[1]] for d in datas])
            errors[:, i - 1] = np.linalg.norm(pos - waypoints[:, i, :2], axis=1)
    finally:
        env.data = own
    return errors
