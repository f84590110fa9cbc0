"""An obstacle means one thing everywhere: solid in the physics and an avoid term in the goal.

`with_avoid_terms` adds, to a goal spec, an avoid term for each obstacle the goal does not
already avoid, with the world's declared margin and weight (`World.obstacle_avoid`), so that the
CLI's `--obstacle`, a scenario's obstacles and a drawn obstacle all tell the planner the same.
"""

from __future__ import annotations

from collections.abc import Sequence

from dog_core.goals.goal import parse_goal
from dog_core.goals.terms import Avoid
from dog_core.shapes import parse_shape


def with_avoid_terms(spec: str, obstacles: Sequence[str], params: str, dims: tuple[str, ...]) -> str:
    """`spec` plus `avoid:<shape>,<params>` for every obstacle spec not already avoided in it."""
    avoided = {t.shape.to_spec() for t in parse_goal(spec, dims).terms if isinstance(t, Avoid)}
    extra = []
    for o in obstacles:
        shape = parse_shape(o).to_spec()
        if shape not in avoided:
            avoided.add(shape)
            extra.append(f"avoid:{shape}" + (f",{params}" if params else ""))
    return " ; ".join(p for p in (spec.strip(), *extra) if p)
