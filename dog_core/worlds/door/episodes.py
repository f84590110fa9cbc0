"""AdroitHandDoor-v1 episodes stepped in lockstep by the agent (`EpisodeBatch`).

The env places the door at random on each reset by writing the door body's position into the
model; episodes here share one model, so each keeps its own door position and puts it back in the
model before its physics steps (`DoorEpisodes.step`)."""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.planning.episodes import NoObstacles
from dog_core.worlds.door.env import STATE_DIMS, door_step, observe


class DoorEpisodes(NoObstacles):
    """Door episodes, episode e starting from `env.reset(seed=seeds[e])` (the hand at rest, the door
    closed and placed at random). Nothing ends an episode early: it runs to `max_steps`."""

    def __init__(self, env, seeds: list[int]) -> None:
        u = env.unwrapped
        self.u, self.model = u, u.model
        self.door_body = u.door_body_id
        self.n, self.action_dim = len(seeds), int(env.action_space.shape[0])
        self.datas: list[mujoco.MjData] = []
        self.door_pos = np.zeros((self.n, 3))
        self.obs = np.zeros((self.n, len(STATE_DIMS)))
        for e, seed in enumerate(seeds):
            env.reset(seed=int(seed))
            self.door_pos[e] = self.model.body_pos[self.door_body]
            d = mujoco.MjData(self.model)
            d.qpos[:], d.qvel[:] = u.data.qpos, u.data.qvel
            mujoco.mj_forward(self.model, d)
            observe(u, d, self.obs[e])
            self.datas.append(d)

    def place(self, e: int) -> None:
        """Put episode e's door into the shared model (before stepping or drawing it)."""
        self.model.body_pos[self.door_body] = self.door_pos[e]

    def observe(self) -> np.ndarray:
        return self.obs.astype(np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        self.place(e)
        reward = door_step(self.u, self.model, self.datas[e], np.asarray(action, dtype=np.float64), self.obs[e])
        return reward, False
