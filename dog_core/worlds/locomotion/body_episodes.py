"""A locomotion body's episodes stepped in lockstep by the agent (`EpisodeBatch`)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dog_core.planning.episodes import NoObstacles


class BodyEpisodes(NoObstacles):
    """Episodes of a gymnasium MuJoCo locomotion env, episode e from `env.reset(seed=seeds[e])`, one
    env each, stepped through the env's own `step` (its reward and termination, unwrapped, so the
    agent sets the episode length)."""

    def __init__(self, env_id: str, seeds: list[int]) -> None:
        self.envs = [gym.make(env_id).unwrapped for _ in seeds]
        self.n = len(seeds)
        space = self.envs[0].action_space
        self.action_dim = int(space.shape[0])
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(self.envs, seeds)]).astype(np.float64)
        self.x0 = self.x()

    def x(self) -> np.ndarray:
        """[E] each root's forward position (not in the observation; `x0` at the start)."""
        return np.array([env.data.qpos[0] for env in self.envs])

    def observe(self) -> np.ndarray:
        return self.obs.astype(np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        a = np.clip(np.asarray(action, dtype=np.float64), self.low, self.high)
        obs, reward, terminated, _, _ = self.envs[e].step(a)
        self.obs[e] = obs
        return float(reward), bool(terminated)

    def close(self) -> None:
        for env in self.envs:
            env.close()
