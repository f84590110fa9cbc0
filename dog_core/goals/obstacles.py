"""An obstacle means one thing everywhere: solid in the physics and an avoid term in the goal.

`with_avoid_terms` adds, to a goal spec, an avoid term for each obstacle the goal does not
already avoid, with the world's declared margin and weight (`World.obstacle_avoid`), so that the
CLI's `--obstacle`, a scenario's obstacles and a drawn obstacle all tell the planner the same.
"""

from __future__ import annotations

from collections.abc import Sequence

from dog_core.goals.batch import GoalBatch
from dog_core.goals.goal import Goal, parse_goal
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


def goal_with_avoid_terms(
    goal: Goal | GoalBatch, obstacles: Sequence[Sequence[str]], params: str, dims
) -> Goal | GoalBatch:
    """`goal` (one for every episode, or a `GoalBatch`) with episode e's avoid terms added for the
    solid obstacles `obstacles[e]` it does not already avoid: one Goal where every episode ends up
    with the same terms, else a GoalBatch. The goal itself where nothing is added."""
    goals = goal.goals if isinstance(goal, GoalBatch) else [goal] * len(obstacles)
    out = []
    for g, obs in zip(goals, obstacles):
        avoided = {t.shape.to_spec() for t in g.terms if isinstance(t, Avoid)}
        missing = [o for o in obs if parse_shape(o).to_spec() not in avoided]
        out.append(
            Goal(g.terms + parse_goal(with_avoid_terms("", missing, params, dims), dims).terms) if missing else g
        )
    if all(a is b for a, b in zip(out, goals)):
        return goal
    if all(o.to_spec() == out[0].to_spec() for o in out):
        return out[0]
    return GoalBatch(out)
