"""The messages a language model is sent: the grammar, the world's own sheet, the obstacles in
force, worked examples, then the user's sentence.

Why built from the world: the model can only name dims and places it is told of; everything it
needs (every dim's meaning, unit and range, the layout, the solid obstacles) comes from the
world's `LanguageSheet` and the caller's obstacles, so a new world is described by declaring one.
"""

from __future__ import annotations

import json

from dog_core.language.grammar import grammar_text
from dog_core.worlds.base import LanguageSheet

ANSWER_FORMAT = (
    'Answer with one JSON object and nothing else: {"spec": "<the goal in the grammar>", '
    '"explanation": "<one short sentence saying what the goal asks>"}. Never write code: a '
    "Python function or anything outside the grammar is refused."
)


def system_prompt(
    scene: str, sheet: LanguageSheet, obstacles: tuple[str, ...], state: dict[str, float] | None = None
) -> str:
    dims = "\n".join(f"- {d.name}: {d.meaning} ({d.unit}, usually {d.low:g}..{d.high:g})" for d in sheet.dims)
    solid = (
        "Solid obstacles in force (the planner already avoids each of them; a target inside one is refused):\n"
        + "\n".join(f"- {o}" for o in obstacles)
        if obstacles
        else "No solid obstacles are in force beyond the world's own walls."
    )
    return (
        f"You turn a user's sentence into a goal for a diffusion planner in the scene {scene!r}.\n\n"
        f"The world: {sheet.task}\n\nIts state dims (use these names only):\n{dims}\n\n{solid}\n\n"
        + (f"The robot's state now: {', '.join(f'{k}={v:.2f}' for k, v in state.items())}.\n\n" if state else "")
        + f"The goal grammar:\n{grammar_text()}\n\n{ANSWER_FORMAT}"
    )


def messages(
    scene: str, sheet: LanguageSheet, obstacles: tuple[str, ...], sentence: str, state: dict[str, float] | None = None
) -> list[dict]:
    """The chat: system prompt, the world's examples as user/assistant turns, the sentence."""
    out = [{"role": "system", "content": system_prompt(scene, sheet, obstacles, state)}]
    for text, spec, why in sheet.examples:
        out.append({"role": "user", "content": text})
        out.append({"role": "assistant", "content": json.dumps({"spec": spec, "explanation": why})})
    out.append({"role": "user", "content": sentence})
    return out


def repair_message(spec: str, error: str) -> dict:
    """What goes back to the model when its answer was refused: the parser's own error."""
    return {
        "role": "user",
        "content": f"That answer was refused: {error} (spec: {spec!r}). {ANSWER_FORMAT}",
    }
