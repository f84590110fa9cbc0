"""The point-mass maze as a Gymnasium environment, simulated in MuJoCo.

Observation (x, y, vx, vy): the particle's world position and velocity; cell (i, j) is centred at
(i, j). Action: a 2D force command in [-1, 1] (scaled by the motors' gear 100). As in D4RL's
maze2d, velocity is clipped to [-5, 5] before each step and one env step is one 0.01 s physics
step. `reset(options=...)` takes a start state and extra solid obstacles (the paper's zero-shot
"new environment" case); `info` reports contact with walls and with those obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from dog_core.errors import DogError
from dog_core.shapes import Shape, parse_shape
from dog_core.worlds.maze.layouts import MazeLayout, get_layout
from dog_core.worlds.maze.mjcf import PARTICLE_RADIUS, build_maze_mjcf, obstacle_geom_name

STATE_DIMS = ("x", "y", "vx", "vy")
ACTION_DIMS = ("fx", "fy")
MAX_SPEED = 5.0
# D4RL's maze2d reset: a random free cell plus this much uniform position noise and normal
# velocity noise.
RESET_POS_NOISE = 0.1
RESET_VEL_NOISE = 0.1
# D4RL's sparse reward: 1 within this distance of the target.
TARGET_RADIUS = 0.5


def as_shapes(obstacles: Sequence[Shape | str] | None) -> tuple[Shape, ...]:
    """Obstacles given as shapes or as spec strings (`circle,cx=..`), as shapes."""
    if obstacles is None:
        return ()
    return tuple(parse_shape(o) if isinstance(o, str) else o for o in obstacles)


class PointMazeEnv(gym.Env):
    """A MuJoCo point mass in a maze (D4RL maze2d conventions, integer cell centres)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        layout: str | MazeLayout = "open",
        obstacles: Sequence[Shape | str] | None = None,
    ) -> None:
        self.layout = get_layout(layout) if isinstance(layout, str) else layout
        self.state_dims = STATE_DIMS
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._target: np.ndarray | None = None
        self.obstacles: tuple[Shape, ...] = ()
        self._set_obstacles(as_shapes(obstacles))

    # -- world -----------------------------------------------------------------------------
    def _check_obstacles(self, obstacles: tuple[Shape, ...]) -> None:
        x_min, y_min, x_max, y_max = self.layout.bounds
        for shape in obstacles:
            b0, b1, b2, b3 = shape.bounds
            if b0 < x_min or b1 < y_min or b2 > x_max or b3 > y_max:
                raise DogError(
                    f"obstacle {shape.to_spec()} lies outside the maze, whose extent is "
                    f"x in [{x_min}, {x_max}], y in [{y_min}, {y_max}]"
                )

    def _set_obstacles(self, obstacles: tuple[Shape, ...]) -> None:
        """Validate obstacles and rebuild the MuJoCo model with them as solid geoms."""
        self._check_obstacles(obstacles)
        if obstacles == self.obstacles and hasattr(self, "model"):
            return
        self.obstacles = obstacles
        self.model = mujoco.MjModel.from_xml_string(build_maze_mjcf(self.layout, obstacles))
        self.data = mujoco.MjData(self.model)
        self._particle_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "particle_geom")
        self._obstacle_geoms = {
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, obstacle_geom_name(k))
            for k in range(len(obstacles))
        }

    def is_free(self, x: float, y: float, radius: float = PARTICLE_RADIUS) -> bool:
        """Whether the particle fits at (x, y): clear of walls and of the extra obstacles."""
        if not self.layout.is_free_point(x, y, radius):
            return False
        return all(shape.distance(x, y) >= radius for shape in self.obstacles)

    # -- Gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset to `options["start"]` ((x, y) or (x, y, vx, vy)) or to a random free cell.

        `options["obstacles"]` (shapes or spec strings) replaces the extra obstacles;
        `options["target"]` (x, y) turns on D4RL's sparse reward (1 within 0.5 of it).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"start", "obstacles", "target"}
        if unknown:
            raise DogError(f"unknown reset option(s) {sorted(unknown)}; known: start, obstacles, target")
        # Validate everything before changing anything, so a refused reset loses nothing.
        obstacles = as_shapes(options["obstacles"]) if "obstacles" in options else self.obstacles
        self._check_obstacles(obstacles)
        start = None
        if options.get("start") is not None:
            start = self._parse_start(options["start"], obstacles)
        if "target" in options and options["target"] is not None:
            target = np.asarray(options["target"], dtype=np.float64).reshape(-1)
            if target.shape != (2,) or not np.isfinite(target).all():
                raise DogError(f"target must be two finite numbers (x, y), got {options['target']!r}")
            self._target = target
        elif "target" in options:
            self._target = None
        self._set_obstacles(obstacles)
        qpos, qvel = start if start is not None else self._random_start()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        return self._obs(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise DogError(f"action must have 2 components (fx, fy), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise DogError(f"action must be finite, got {a.tolist()}")
        self.advance(float(a[0]), float(a[1]))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        obs = self._obs()
        reward = 0.0
        if self._target is not None and np.linalg.norm(obs[:2] - self._target) <= TARGET_RADIUS:
            reward = 1.0
        return obs, reward, False, False, self._info()

    # -- fast path ---------------------------------------------------------------------------
    def advance(self, ax: float, ay: float) -> tuple[float, float, float, float]:
        """One env step on plain floats, for the data generator's hot loop (no info, no checks).

        Clips the action to [-1, 1] and the velocity to [-5, 5] (D4RL's order), then steps.
        """
        d = self.data
        d.ctrl[0] = -1.0 if ax < -1.0 else (1.0 if ax > 1.0 else ax)
        d.ctrl[1] = -1.0 if ay < -1.0 else (1.0 if ay > 1.0 else ay)
        qv = d.qvel
        vx, vy = float(qv[0]), float(qv[1])
        if not (-MAX_SPEED <= vx <= MAX_SPEED and -MAX_SPEED <= vy <= MAX_SPEED):
            qv[0] = min(max(vx, -MAX_SPEED), MAX_SPEED)
            qv[1] = min(max(vy, -MAX_SPEED), MAX_SPEED)
        mujoco.mj_step(self.model, d)
        qp, qv = d.qpos, d.qvel
        return float(qp[0]), float(qp[1]), float(qv[0]), float(qv[1])

    # -- helpers -----------------------------------------------------------------------------
    def _parse_start(self, start: Any, obstacles: tuple[Shape, ...]) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(start, dtype=np.float64).reshape(-1)
        if s.shape not in ((2,), (4,)) or not np.isfinite(s).all():
            raise DogError(f"start must be (x, y) or (x, y, vx, vy) finite numbers, got {start!r}")
        x, y = float(s[0]), float(s[1])
        if not self.layout.is_free_point(x, y, PARTICLE_RADIUS):
            raise DogError(f"start ({x:g}, {y:g}) is inside a wall or outside the maze {self.layout.name!r}")
        for shape in obstacles:
            if shape.distance(x, y) < PARTICLE_RADIUS:
                raise DogError(f"obstacle {shape.to_spec()} covers the start ({x:g}, {y:g})")
        vel = s[2:] if s.shape == (4,) else np.zeros(2)
        return s[:2].copy(), np.clip(vel, -MAX_SPEED, MAX_SPEED)

    def _random_start(self) -> tuple[np.ndarray, np.ndarray]:
        cells = [c for c in self.layout.free_cells if self.is_free(c[0], c[1], PARTICLE_RADIUS + RESET_POS_NOISE * 1.5)]
        if not cells:
            raise DogError("the obstacles cover every free cell: no start is left")
        i, j = cells[int(self.np_random.integers(len(cells)))]
        pos = np.array([i, j], dtype=np.float64) + self.np_random.uniform(-RESET_POS_NOISE, RESET_POS_NOISE, 2)
        vel = self.np_random.normal(0.0, RESET_VEL_NOISE, 2)
        return pos, vel

    def _obs(self) -> np.ndarray:
        d = self.data
        return np.array([d.qpos[0], d.qpos[1], d.qvel[0], d.qvel[1]], dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        wall = obstacle = False
        for k in range(self.data.ncon):
            c = self.data.contact[k]
            if self._particle_geom not in (c.geom1, c.geom2):
                continue
            other = c.geom2 if c.geom1 == self._particle_geom else c.geom1
            if other in self._obstacle_geoms:
                obstacle = True
            else:
                wall = True
        return {"wall_contact": wall, "obstacle_contact": obstacle}
