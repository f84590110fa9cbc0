"""Point-maze episodes from given starts, stepped in lockstep by the agent (`EpisodeBatch`)."""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.worlds.maze.env import PointMazeEnv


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
