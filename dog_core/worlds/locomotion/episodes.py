"""Hopper-v5 episodes stepped in lockstep by the agent (`EpisodeBatch`)."""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.errors import DogError
from dog_core.planning.episodes import NoObstacles
from dog_core.worlds.locomotion.env import STATE_DIMS, hopper_step, is_default_hopper_v5


class HopperEpisodes(NoObstacles):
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
        self.datas, self.obs = [], np.zeros((self.n, len(STATE_DIMS)))
        for e, seed in enumerate(seeds):
            self.obs[e] = env.reset(seed=int(seed))[0]
            d = mujoco.MjData(self.model)
            d.qpos[:], d.qvel[:] = u.data.qpos, u.data.qvel
            mujoco.mj_forward(self.model, d)
            self.datas.append(d)
        self.x0 = self.x()

    def x(self) -> np.ndarray:
        """[E] each torso's forward position (not in the observation; `x0` at the start)."""
        return np.array([d.qpos[0] for d in self.datas])

    def observe(self) -> np.ndarray:
        return self.obs.astype(np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        a = np.clip(np.asarray(action, dtype=np.float64), self.low, self.high)
        reward, healthy = hopper_step(self.model, self.datas[e], a, self.nstep, self.dt, self.obs[e])
        return reward, not healthy
