"""A sentence to a checked goal spec: ask the model, read its answer as data, check it with the
goal parser and the world, and send the parser's error back for at most `MAX_REPAIRS` rounds.

Why the answer is only ever parsed: a model's answer is untrusted text. It is read as JSON (or,
failing that, as the spec line itself), and the spec goes through `parse_goal`, whose `expr`
terms are checked against an allowlist and compiled to torch closures; nothing in it is passed to
`eval`/`exec`, imported or called. A Python function for an answer is refused like any other
text outside the grammar.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.language.client import ChatClient
from dog_core.language.prompt import messages, repair_message

MAX_REPAIRS = 2
"""Rounds in which a refused answer goes back to the model with the error (3 answers at most)."""
MAX_SPEC_CHARS = 2000

_FENCE = re.compile(r"```(?:[a-zA-Z]+[ \t]*\n)?\s*(.*?)```", re.DOTALL)


@dataclass(frozen=True)
class TextGoal:
    """What a sentence became: the checked spec, the model's one-line explanation, how many
    answers it took, and which model gave them."""

    text: str
    spec: str
    explanation: str
    rounds: int
    model: str

    @property
    def answers(self) -> str:
        """ "1 answer" or "N answers": how the commands report the rounds."""
        return f"{self.rounds} answer{'s' if self.rounds > 1 else ''}"

    def to_json(self) -> dict:
        return {
            "text": self.text,
            "spec": self.spec,
            "explanation": self.explanation,
            "rounds": self.rounds,
            "model": self.model,
        }


def read_answer(answer: str) -> tuple[str, str]:
    """(spec, explanation) from a model's answer: a JSON object with "spec" (bare, in a code fence or
    inside prose), else the fenced or last line as the spec itself."""
    fenced = _FENCE.findall(answer)
    candidates = [answer.strip(), *(m.strip() for m in fenced)]
    start, end = answer.find("{"), answer.rfind("}")
    if 0 <= start < end:
        candidates.append(answer[start : end + 1])
    for c in candidates:
        try:
            obj = json.loads(c)
        except ValueError:
            continue
        if isinstance(obj, dict) and isinstance(obj.get("spec"), str):
            why = obj.get("explanation")
            return obj["spec"].strip(), why.strip() if isinstance(why, str) else ""
    body = fenced[0] if fenced else answer
    lines = [ln.strip().strip("`").strip() for ln in body.strip().splitlines() if ln.strip()]
    if not lines:
        return "", ""
    line = lines[-1] if not fenced else " ".join(lines)
    return re.sub(r"^(spec|goal)\s*[:=]\s*", "", line, flags=re.IGNORECASE).strip().strip("'\""), ""


def check_spec(spec: str, world, obstacles: tuple[str, ...], check: Callable[[str], None] | None = None) -> str:
    """The spec, checked as a goal of `world` with `obstacles` in force (and by `check`, the
    caller's own test); a one-line error if not."""
    if not spec:
        raise DogError("the answer holds no goal spec")
    if len(spec) > MAX_SPEC_CHARS:
        raise DogError(f"the spec is {len(spec)} characters long (at most {MAX_SPEC_CHARS})")
    try:
        goal = parse_goal(spec, world.scene.state_dims)
        if not goal.terms:
            raise DogError("the spec holds no goal term")
        world.check_goal(spec, obstacles)
        if check is not None:
            check(goal.to_spec())
    except DogError:
        raise
    except Exception as e:  # noqa: BLE001 - any parser failure on untrusted text is a refusal, not a crash
        raise DogError(f"the spec cannot be read: {type(e).__name__}") from None
    return goal.to_spec()


def goal_from_text(
    sentence: str,
    world,
    client: ChatClient,
    obstacles: tuple[str, ...] = (),
    state: dict[str, float] | None = None,
    check: Callable[[str], None] | None = None,
) -> TextGoal:
    """Ask `client`'s model for `sentence` as a goal of `world` (`state`: where the robot is now,
    by dim name; `check`: the caller's own test of a spec, whose DogError is sent back like the
    parser's); the checked spec, or a one-line error after `MAX_REPAIRS` repair rounds."""
    sentence = " ".join(sentence.split())
    if not sentence:
        raise DogError("--text is empty: describe the goal in words")
    chat = messages(world.scene.name, world.language(), tuple(obstacles), sentence, state)
    error = ""
    for rounds in range(1, MAX_REPAIRS + 2):
        answer = client.complete(chat)
        spec, why = read_answer(answer)
        try:
            checked = check_spec(spec, world, tuple(obstacles), check)
        except DogError as e:
            error = str(e)
            chat += [{"role": "assistant", "content": answer[:MAX_SPEC_CHARS]}, repair_message(spec[:200], error)]
            continue
        return TextGoal(sentence, checked, why or "(no explanation given)", rounds, client.model)
    raise DogError(
        f"the language model's answer is not a goal for {world.scene.name} after {MAX_REPAIRS + 1} answers: {error}"
    )
