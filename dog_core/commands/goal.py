"""`goal`: a sentence turned into a checked goal spec by a language model (`dog_core.language`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import tyro

from dog_core.commands.common import LanguageFlags, SceneFlags, check_outputs, write_json
from dog_core.errors import DogError
from dog_core.worlds.registry import get_world


@dataclass
class GoalFromText(SceneFlags, LanguageFlags):
    """Turn a sentence into a goal spec with a language model; the spec is the last line printed."""

    obstacle: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """a solid obstacle in force (repeatable): the model is told of it"""
    json: str | None = None
    """write spec, explanation, rounds and model to this JSON file"""


def run(args: GoalFromText) -> int:
    if args.text is None:
        raise DogError('goal needs --text "SENTENCE"')
    world = get_world(args.scene)
    check_outputs(json=(args.json, "json"))  # before the model is asked (and paid for)
    said = args.goal_from_text(world, tuple(args.obstacle))
    write_json(args.json, said.to_json() | {"scene": world.scene.name, "obstacles": list(args.obstacle)})
    print(f"# {said.explanation} ({said.model}, {said.answers})")
    print(said.spec)
    return 0
