"""Batches of episodes the closed-loop agent steps in lockstep, one MuJoCo `MjData` each.

Why a batch and not E gym envs: the agent plans for every live episode in one sampler call, then
steps each episode's physics with its own action; gymnasium's vector envs would add processes
or wrappers for what is a loop over `mj_step`. Each world says what its observation is, what
ends an episode (the hopper falling) and what counts as touching an obstacle (the maze).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class EpisodeBatch(Protocol):
    """E episodes stepped one at a time by the agent."""

    n: int
    action_dim: int

    def observe(self) -> np.ndarray:
        """[E, D] float32: every episode's current observation (finished ones too)."""

    def step(self, e: int, action: np.ndarray) -> tuple[float, bool]:
        """Advance episode e by one env step; returns (reward, terminated)."""

    def solid_obstacles(self) -> list[tuple[str, ...]]:
        """Per episode: the shape specs of the solid obstacles its env holds (the agent adds their
        avoid terms to the goal, `AgentConfig.obstacle_avoid`)."""

    def ground_goal(self, goal):
        """`goal` as this batch's world measures it (a maze with inner walls: each `reach` through
        its corridors; elsewhere the goal itself)."""

    def touched_obstacle(self, e: int) -> bool:
        """Whether episode e is now in contact with an added obstacle."""

    def close(self) -> None:
        """Give back whatever the batch borrowed from its env."""


class NoObstacles:
    """The obstacle members of an episode batch whose world has none (the hopper, the door). Mixed
    into such a batch's class (it needs `self.n`)."""

    n: int

    def ground_goal(self, goal):
        return goal

    def solid_obstacles(self) -> list[tuple[str, ...]]:
        return [()] * self.n

    def touched_obstacle(self, e: int) -> bool:
        return False

    def close(self) -> None:
        pass
