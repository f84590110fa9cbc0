"""The goal grammar as the model is told it: one line per term kind, with its parameters.

Why its own module: the prompt must teach exactly the grammar the parser accepts; a test checks
that every kind the parser knows (`dog_core.goals.goal.KINDS`) is described here and that every
example spec parses.
"""

from __future__ import annotations

TERMS: dict[str, str] = {
    "reach": "reach:D1=v1,D2=v2[,at=end|any|mean] - bring the named dims to the values (at the plan's end; "
    "at=any: at its closest step; at=mean: get there and stay)",
    "partial": "partial:D=v - the same for some dims only, the rest free",
    "path_length": "path_length:sign=1[,every=4] - a short path (sign=1, stay close) or a long one (sign=-1, go far)",
    "stay_close": "stay_close - the same as path_length:sign=1",
    "move_far": "move_far - the same as path_length:sign=-1",
    "speed": "speed:sign=1 - low speed (sign=1) or high speed (sign=-1), from the velocity dims",
    "direction": "direction:dx=1,dy=-1[,at=mean] - move along the heading (dx, dy) in the floor plane",
    "avoid": "avoid:circle,cx=3,cy=3,r=0.6 or avoid:box,x0=2,y0=2,x1=3,y1=4 [,margin=0.25] - keep out of a "
    "region of the floor",
    "follow": "follow:path=1 1|3 3|5 1 - follow a polyline through the floor points given",
    "maximize": "maximize:D - raise the plan's mean of dim D",
    "minimize": "minimize:D - lower the plan's mean of dim D",
    "above": "above:D=level - keep dim D above the level (a guard, zero cost inside it)",
    "below": "below:D=level - keep dim D below the level",
    "expr": "expr:EXPRESSION - any expression of the dims, reduced to one number per plan, lower is better: "
    "numbers, dim names (each a sequence over the plan), + - * / **, indexing like x[-1], and the "
    "functions mean sum min max first last diff abs sqrt exp log sin cos tanh softplus relu hypot",
}

RULES = (
    "A goal is one or more terms separated by ' ; '. Any term takes ',w=WEIGHT' (default 1) to weigh "
    "it against the others. Lower energy is better; the planner is steered towards it. Use only the "
    "term kinds and the dim names listed; write numbers as plain decimals."
)


def grammar_text() -> str:
    return RULES + "\n" + "\n".join(f"- {line}" for line in TERMS.values())
