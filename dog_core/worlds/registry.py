"""The scenes every command and the playground can open, each served by its world's folder.

Adding a world is adding a folder under `dog_core/worlds/` whose `worlds()` returns its `World`
objects, and naming that folder in `FAMILIES`.
"""

from __future__ import annotations

import importlib
from functools import cache

from dog_core.errors import DogError
from dog_core.worlds.base import ASSETS, Scene, World

FAMILIES = ("maze", "locomotion", "door")
"""The world folders, in the order their scenes are listed."""
DEFAULT_SCENE = "maze2d-open"

__all__ = ["ASSETS", "DEFAULT_SCENE", "FAMILIES", "SCENES", "Scene", "World", "get_scene", "get_world", "worlds"]


@cache
def worlds() -> dict[str, World]:
    """Every scene's world, by scene name."""
    out: dict[str, World] = {}
    for family in FAMILIES:
        for world in importlib.import_module(f"dog_core.worlds.{family}.world").worlds():
            out[world.scene.name] = world
    return out


def get_world(name: str) -> World:
    """The world serving scene `name`, or a DogError listing the known scenes."""
    known = worlds()
    if name not in known:
        raise DogError(f"unknown scene {name!r}; known scenes: {', '.join(known)}")
    return known[name]


def get_scene(name: str) -> Scene:
    """The scene called `name`, or a DogError listing the known ones."""
    return get_world(name).scene


def _scenes() -> dict[str, Scene]:
    return {n: w.scene for n, w in worlds().items()}


SCENES: dict[str, Scene] = _scenes()


def generate_command(dataset_id: str) -> str:
    """The `generate` command that makes `dataset_id`, for "not found" errors: the world that makes
    it says how (a hopper level's id needs `--scene hopper --level L`)."""
    for world in worlds().values():
        if (command := world.generate_command(dataset_id)) is not None:
            return command
    return f"python -m dog_core generate --scene SCENE --dataset-id {dataset_id}"


def load_dataset(dataset_id: str):
    """`load_offline_dataset`, whose "not found" error names the command that makes the id."""
    from dog_core.data.loader import load_offline_dataset

    return load_offline_dataset(dataset_id, make_command=generate_command(dataset_id))
