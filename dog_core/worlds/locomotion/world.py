"""The locomotion family's worlds: the hopper (`hopper_world.py`), HalfCheetah and Walker2d
(`body_world.py`), planar bodies on one machinery (ARS, the rollouts, the D4RL-style levels,
the reward table)."""

from __future__ import annotations

from dog_core.worlds.locomotion.body_world import LocomotionWorld
from dog_core.worlds.locomotion.body_world import worlds as body_worlds
from dog_core.worlds.locomotion.hopper_world import HopperWorld


def worlds() -> list[HopperWorld | LocomotionWorld]:
    return [HopperWorld(), *body_worlds()]
