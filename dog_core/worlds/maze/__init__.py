"""Worlds: the MuJoCo point-mass maze (and later the hopper), registered with Gymnasium."""

from __future__ import annotations

import gymnasium as gym

from dog_core.worlds.maze.env import ACTION_DIMS, STATE_DIMS, PointMazeEnv
from dog_core.worlds.maze.layouts import LAYOUT_TEXTS, MazeLayout, get_layout, parse_layout

# D4RL's maze2d episode limits (open uses D4RL's 150 for its smaller open maze).
MAZE_EPISODE_STEPS = {"open": 150, "umaze": 300, "medium": 600, "large": 800}


def maze_env_id(layout: str) -> str:
    return f"dog/maze2d-{layout}-v0"


for _name in LAYOUT_TEXTS:
    if maze_env_id(_name) not in gym.registry:
        gym.register(
            id=maze_env_id(_name),
            entry_point="dog_core.worlds.maze.env:PointMazeEnv",
            kwargs={"layout": _name},
            max_episode_steps=MAZE_EPISODE_STEPS[_name],
        )

__all__ = [
    "ACTION_DIMS",
    "LAYOUT_TEXTS",
    "MAZE_EPISODE_STEPS",
    "STATE_DIMS",
    "MazeLayout",
    "PointMazeEnv",
    "get_layout",
    "maze_env_id",
    "parse_layout",
]
