"""Batches of episodes the closed-loop agent steps in lockstep, one MuJoCo `MjData` each.

Why a batch and not E gym envs: the agent plans for every live episode in one sampler call, then
steps each episode's physics with its own action; gymnasium's vector envs would add processes
or wrappers for what is a loop over `mj_step`. Each world says what its observation is, what
ends an episode (the hopper falling) and what counts as touching an obstacle (the maze).
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from dog_core.envs.hopper import hopper_step, is_default_hopper_v5
from dog_core.envs.point_maze import PointMazeEnv
from dog_core.errors import DogError


class EpisodeBatch(Protocol):
    """E episodes stepped one at a time by the agent."""

    n: int
    action_dim: int

    def observe(self) -> np.ndarray:
        """[E, D] float32: every episode's current observation (finished ones too)."""

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        """Advance episode e by one env step; returns (reward, terminated)."""

    def touched_obstacle(self, e: int) -> bool:
        """Whether episode e is now in contact with an added obstacle."""

    def close(self) -> None:
        """Give back whatever the batch borrowed from its env."""


class MazeEpisodes:
    """Point-maze episodes from given starts [E, 2 or 4]; the env's obstacles are solid."""

    action_dim = 2

    def __init__(self, env: PointMazeEnv, starts: np.ndarray) -> None:
        starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
        self.env, self.n = env, len(starts)
        self.datas = []
        for s in starts:
            env.reset(options={"start": s})  # validates each start against walls and obstacles
            d = mujoco.MjData(env.model)
            d.qpos[:] = s[:2]
            d.qvel[:] = s[2:4] if len(s) == 4 else 0.0
            mujoco.mj_forward(env.model, d)
            self.datas.append(d)
        self._own = env.data
        self._obstacles, self._particle = env._obstacle_geoms, env._particle_geom

    def observe(self) -> np.ndarray:
        return np.array([[d.qpos[0], d.qpos[1], d.qvel[0], d.qvel[1]] for d in self.datas], dtype=np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        self.env.data = self.datas[e]
        self.env.advance(float(action[0]), float(action[1]))
        return 0.0, False

    def touched_obstacle(self, e: int) -> bool:
        d = self.datas[e]
        for c in range(d.ncon):
            g1, g2 = d.contact[c].geom1, d.contact[c].geom2
            if self._particle in (g1, g2) and (g1 in self._obstacles or g2 in self._obstacles):
                return True
        return False

    def close(self) -> None:
        self.env.data = self._own


class HopperEpisodes:
    """Hopper-v5 episodes, episode e starting from `env.reset(seed=seeds[e])` (the standing pose
    plus gymnasium's +-0.005 reset noise); an episode terminates when the hopper is unhealthy
    (falls), exactly as the env would end it."""

    def __init__(self, env, seeds: list[int]) -> None:
        u = env.unwrapped
        if not is_default_hopper_v5(u):
            raise DogError("hopper episodes need gymnasium's Hopper-v5 with its default parameters")
        self.model, self.nstep, self.dt = u.model, u.frame_skip, u.dt
        self.n, self.action_dim = len(seeds), int(env.action_space.shape[0])
        self.low, self.high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
        self.datas, self.obs = [], np.zeros((self.n, 11))
        for e, seed in enumerate(seeds):
            self.obs[e] = env.reset(seed=int(seed))[0]
            d = mujoco.MjData(self.model)
            d.qpos[:], d.qvel[:] = u.data.qpos, u.data.qvel
            mujoco.mj_forward(self.model, d)
            self.datas.append(d)

    def x(self) -> np.ndarray:
        """[E] each torso's forward position (not in the observation)."""
        return np.array([d.qpos[0] for d in self.datas])

    def observe(self) -> np.ndarray:
        return self.obs.astype(np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        a = np.clip(np.asarray(action, dtype=np.float64), self.low, self.high)
        reward, healthy = hopper_step(self.model, self.datas[e], a, self.nstep, self.dt, self.obs[e])
        return reward, not healthy

    def touched_obstacle(self, e: int) -> bool:
        return False

    def close(self) -> None:
        pass
