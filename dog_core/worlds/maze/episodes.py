"""Point-maze episodes from given starts, stepped in lockstep by the agent (`EpisodeBatch`)."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from dog_core.worlds.maze.env import PointMazeEnv


class MazeEpisodes:
    """Point-maze episodes from given starts [E, 2 or 4]; the env's obstacles are solid. `env` is
    one env for every episode, or one per episode (a suite, each case with its own obstacles)."""

    action_dim = 2

    def __init__(self, env: PointMazeEnv | Sequence[PointMazeEnv], starts: np.ndarray) -> None:
        starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
        self.n = len(starts)
        self.envs = list(env) if isinstance(env, Sequence) else [env] * self.n
        if len(self.envs) != self.n:
            raise ValueError(f"{len(self.envs)} envs for {self.n} starts")
        self.env = self.envs[0]
        self.datas = []
        for e, s in zip(self.envs, starts):
            e.reset(options={"start": s})  # validates each start against walls and obstacles
            d = mujoco.MjData(e.model)
            d.qpos[:] = s[:2]
            d.qvel[:] = s[2:4] if len(s) == 4 else 0.0
            mujoco.mj_forward(e.model, d)
            self.datas.append(d)
        self._own = {id(e): e.data for e in self.envs}

    def observe(self) -> np.ndarray:
        return np.array([[d.qpos[0], d.qpos[1], d.qvel[0], d.qvel[1]] for d in self.datas], dtype=np.float32)

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        env = self.envs[e]
        env.data = self.datas[e]
        env.advance(float(action[0]), float(action[1]))
        return 0.0, False

    def solid_obstacles(self) -> list[tuple[str, ...]]:
        return [tuple(shape.to_spec() for shape in env.obstacles) for env in self.envs]

    def ground_goal(self, goal):
        from dog_core.worlds.maze.geodesic import reach_through_maze

        return reach_through_maze(goal, self.env.layout)

    def touched_obstacle(self, e: int) -> bool:
        d, env = self.datas[e], self.envs[e]
        obstacles, particle = env._obstacle_geoms, env._particle_geom
        for c in range(d.ncon):
            g1, g2 = d.contact[c].geom1, d.contact[c].geom2
            if particle in (g1, g2) and (g1 in obstacles or g2 in obstacles):
                return True
        return False

    def close(self) -> None:
        for env in self.envs:
            env.data = self._own[id(env)]
