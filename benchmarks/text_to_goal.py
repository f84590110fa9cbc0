"""How well a language model turns sentences into goals: 33 sentences across the worlds, each
with a check of the spec it should produce, and for the maze sentences the closed loop run.

    python benchmarks/text_to_goal.py --base-url URL --model NAME [--api-key-env VAR] [--episodes 1] [--json OUT]

A local model: start llama.cpp's server (`llama-server -m MODEL.gguf --port 8080`, its API at
http://127.0.0.1:8080/v1), or Ollama (`ollama serve`, http://127.0.0.1:11434/v1, --model the
pulled model's name), or vLLM (`vllm serve NAME`, http://127.0.0.1:8000/v1). For each sentence:
whether a checked spec came back (`dog_core.language.goal_from_text`, repairs included), whether
it passes the sentence's check (the term kinds it must hold, its parameters in range), and for
the maze sentences whether the executed episode did what the goal asks (the goal's own success
test, `Goal.satisfied`, from the world's start with the shipped model and default settings).
`--tiny` runs the first sentence of each world and a 40-step episode (the test suite uses it
against a loopback server).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.language import ChatClient, EndpointConfig, goal_from_text
from dog_core.worlds.base import Scenario
from dog_core.worlds.registry import get_world


def kinds(*required: str, where: Callable[[dict], bool] = lambda t: True) -> Callable:
    """A check: the goal holds each required term kind, and `where(terms)` holds over the
    {kind: term} map (the first term of each kind)."""

    def check(goal) -> bool:
        terms = {}
        for t in goal.terms:
            terms.setdefault(t.kind, t)
        return all(k in terms for k in required) and bool(where(terms))

    return check


def near(term, **targets: tuple[float, float]) -> bool:
    return all(lo <= term.targets.get(d, np.nan) <= hi for d, (lo, hi) in targets.items())


def extremize(dim: str, sign: float) -> Callable:
    return lambda g: any(t.kind in ("maximize", "minimize") and t.dim == dim and t.sign == sign for t in g.terms)


MAZE, HOPPER = "maze2d-open", "hopper"
SENTENCES: list[tuple[str, str, Callable]] = [
    (MAZE, "go to the top right corner", kinds("reach", where=lambda t: near(t["reach"], x=(4, 5.5), y=(4, 5.5)))),
    (
        MAZE,
        "go to the top right corner but stay away from the middle",
        kinds("reach", "avoid", where=lambda t: near(t["reach"], x=(4, 5.5), y=(4, 5.5))),
    ),
    (MAZE, "head to the bottom left", kinds("reach", where=lambda t: near(t["reach"], x=(0.5, 2), y=(0.5, 2)))),
    (MAZE, "reach the point (4, 2)", kinds("reach", where=lambda t: near(t["reach"], x=(3.8, 4.2), y=(1.8, 2.2)))),
    (MAZE, "go to the left edge, any height", kinds("partial", where=lambda t: near(t["partial"], x=(0.5, 1.6)))),
    (MAZE, "get to x = 4, y does not matter", kinds("partial", where=lambda t: near(t["partial"], x=(3.8, 4.2)))),
    (MAZE, "go up to the top, anywhere along it", kinds("partial", where=lambda t: near(t["partial"], y=(4, 5.5)))),
    (MAZE, "move as little as possible", lambda g: any(t.kind in ("path_length", "speed") for t in g.terms)),
    (MAZE, "wander as far as you can", lambda g: any(t.kind in ("path_length", "speed") for t in g.terms)),
    (MAZE, "drift down and to the right", kinds("direction")),
    (MAZE, "head right", lambda g: any(t.kind in ("direction", "reach", "partial") for t in g.terms)),
    (MAZE, "go to (5, 1) while avoiding the square between 2 and 3", kinds("reach", "avoid")),
    (MAZE, "go to the top left but keep away from (2, 4)", kinds("reach", "avoid")),
    (
        MAZE,
        "reach the centre and stay there",
        kinds("reach", where=lambda t: near(t["reach"], x=(2.5, 3.5), y=(2.5, 3.5))),
    ),
    (MAZE, "pass through (1, 5) and then (5, 5)", lambda g: any(t.kind in ("follow", "reach") for t in g.terms)),
    (MAZE, "go to the top right slowly", kinds("reach")),
    (MAZE, "get to (1, 3) fast", kinds("reach")),
    (
        MAZE,
        "stay on the right half of the maze",
        lambda g: any(t.kind in ("above", "partial", "reach", "expr") for t in g.terms),
    ),
    (
        HOPPER,
        "run faster but don't fall",
        lambda g: extremize("vx", -1.0)(g) and any(t.kind == "above" for t in g.terms),
    ),
    (HOPPER, "hop slowly", extremize("vx", 1.0)),
    (HOPPER, "keep your torso low", lambda g: any(t.kind in ("minimize", "below") and "z" in t.dims for t in g.terms)),
    (HOPPER, "stand tall", lambda g: any(t.kind in ("maximize", "above", "expr") for t in g.terms)),
    (HOPPER, "sprint", extremize("vx", -1.0)),
    (
        HOPPER,
        "take it easy and don't fall over",
        lambda g: extremize("vx", 1.0)(g) or any(t.kind == "above" for t in g.terms),
    ),
    (
        HOPPER,
        "hop at about one metre per second",
        lambda g: any(t.kind in ("expr", "minimize", "above", "below") for t in g.terms),
    ),
    (HOPPER, "go as fast as possible while staying upright", extremize("vx", -1.0)),
    (HOPPER, "crouch while moving", lambda g: any(t.kind in ("minimize", "below") for t in g.terms)),
    (HOPPER, "move forward faster with your torso high", extremize("vx", -1.0)),
    (HOPPER, "slow down a lot", extremize("vx", 1.0)),
    (HOPPER, "keep the torso above 1.3 m", lambda g: any(t.kind == "above" for t in g.terms)),
    (HOPPER, "lean back less", lambda g: len(g.terms) > 0),
    (HOPPER, "hop lower and slower", lambda g: extremize("vx", 1.0)(g) or extremize("z", 1.0)(g)),
    (HOPPER, "keep going, but safely", lambda g: len(g.terms) > 0),
]


def closed_loop(world, spec: str, episodes: int, max_steps: int | None) -> float | None:
    """The share of episodes whose executed states satisfy the goal (None: no pass/fail test)."""
    from dog_core.commands.common import load_models
    from dog_core.evaluation.evaluate import evaluate_scenario

    _, planner, executor = load_models(None, world.scene)
    agent = world.agent_defaults()
    if max_steps:
        agent = replace(agent, max_steps=max_steps)
    result = evaluate_scenario(
        world, planner, executor, Scenario("text", spec), episodes, world.sampler_defaults(), agent
    )
    return result.metrics.get("success_rate")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base-url", default=None)
    p.add_argument("--model", default=None)
    p.add_argument("--api-key-env", default="OPENAI_API_KEY")
    p.add_argument("--timeout", type=float, default=60.0)
    p.add_argument("--episodes", type=int, default=1, help="closed-loop episodes per maze sentence (0: none)")
    p.add_argument("--json", default=None)
    p.add_argument("--tiny", action="store_true")
    a = p.parse_args()
    cases = SENTENCES
    if a.tiny:
        cases = [next(c for c in SENTENCES if c[0] == s) for s in (MAZE, HOPPER)]
    client = ChatClient(EndpointConfig(a.base_url, a.model, a.api_key_env, a.timeout))
    rows = []
    for scene, sentence, check in cases:
        world = get_world(scene)
        t0 = time.perf_counter()
        row = {"scene": scene, "sentence": sentence, "spec": None, "rounds": None, "check": False, "executed": None}
        try:
            said = goal_from_text(sentence, world, client)
            row |= {"spec": said.spec, "rounds": said.rounds, "explanation": said.explanation}
            row["check"] = bool(check(parse_goal(said.spec, world.scene.state_dims)))
            if scene.startswith("maze2d") and a.episodes > 0:
                row["executed"] = closed_loop(world, said.spec, a.episodes, 40 if a.tiny else None)
        except DogError as e:
            row["error"] = str(e)
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(
            f"{'PASS' if row['check'] else 'FAIL'} [{scene}] {sentence!r} -> {row['spec'] or row.get('error')}",
            flush=True,
        )
    client.close()
    passed = sum(r["check"] for r in rows)
    executed = [r["executed"] for r in rows if r["executed"] is not None]
    print(f"\n{passed} of {len(rows)} specs pass their check ({100 * passed / len(rows):.0f}%), model {client.model}")
    if executed:
        print(
            f"maze episodes that did what their goal asks: {100 * float(np.mean(executed)):.0f}% over {len(executed)} sentences"
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"model": client.model, "base_url": client.base_url, "rows": rows, "passed": passed}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
