"""The playground's goal state: a list of term rows (spec, weight, enabled), the one source of truth.

Clicks and drawings edit rows (the target is the `reach` row, each drawn obstacle an `avoid` row,
waypoints the `follow` row); the spec text box shows the enabled rows in the CLI grammar and,
when edited, replaces the rows. Target, obstacles and path are read back from the rows, so the
text and the scene can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from dog_core.goals import Goal, parse_goal
from dog_core.goals.goal import parse_term
from dog_core.goals.terms import Avoid, Follow, GoalTerm, Reach
from dog_core.shapes import Shape

DIMS_ANY = ("x", "y")
"""Enough dims to parse an avoid term (it reads only x and y)."""


@dataclass(frozen=True)
class TermRow:
    """One goal term as the UI holds it: its spec without weight, its weight, and whether it is on."""

    spec: str
    weight: float = 1.0
    enabled: bool = True

    @property
    def kind(self) -> str:
        return self.spec.split(":", 1)[0]


def row_of(term: GoalTerm) -> TermRow:
    weight = term.weight
    unweighted = replace(term, weight=1.0) if term.weight != 1.0 else term
    return TermRow(spec=unweighted.to_spec(), weight=weight)


def rows_from_spec(spec: str, dims: tuple[str, ...]) -> list[TermRow]:
    """Rows from a typed spec (raises DogError naming what is wrong)."""
    return [row_of(t) for t in parse_goal(spec, dims).terms]


def build_goal(rows: list[TermRow], dims: tuple[str, ...]) -> Goal:
    terms = []
    for row in rows:
        if row.enabled:
            term = parse_term(row.spec, dims)
            terms.append(replace(term, weight=row.weight) if row.weight != term.weight else term)
    return Goal(terms)


def spec_of(rows: list[TermRow], dims: tuple[str, ...]) -> str:
    return build_goal(rows, dims).to_spec()


def target_of(rows: list[TermRow], dims: tuple[str, ...]) -> tuple[float, float] | None:
    for row in rows:
        if row.kind == "reach":
            term = parse_term(row.spec, dims)
            if isinstance(term, Reach) and {"x", "y"} <= set(term.targets):
                return term.targets["x"], term.targets["y"]
    return None


def obstacles_of(rows: list[TermRow], dims: tuple[str, ...]) -> list[Shape]:
    out = []
    for row in rows:
        if row.kind == "avoid" and row.enabled:
            term = parse_term(row.spec, dims)
            assert isinstance(term, Avoid)
            out.append(term.shape)
    return out


def path_of(rows: list[TermRow], dims: tuple[str, ...]) -> list[tuple[float, float]]:
    for row in rows:
        if row.kind == "follow":
            term = parse_term(row.spec, dims)
            assert isinstance(term, Follow)
            return list(term.path)
    return []


def with_target(rows: list[TermRow], x: float, y: float) -> list[TermRow]:
    """Set (or add) the reach row's target, keeping its weight."""
    spec = f"reach:x={x:.3g},y={y:.3g},at=any"
    for k, row in enumerate(rows):
        if row.kind == "reach":
            return rows[:k] + [replace(row, spec=spec, enabled=True)] + rows[k + 1 :]
    return [TermRow(spec)] + rows


def with_obstacle(rows: list[TermRow], shape: Shape, params: str = "w=20") -> list[TermRow]:
    """A drawn obstacle's avoid row, with the world's margin and weight (`World.obstacle_avoid`), as
    every solid obstacle gets in `evaluate`."""
    return rows + [row_of(parse_term(f"avoid:{shape.to_spec()}" + (f",{params}" if params else ""), DIMS_ANY))]


def with_obstacle_moved(rows: list[TermRow], k: int, x: float, y: float) -> list[TermRow]:
    """Move the k-th (enabled) obstacle so that its centre is at (x, y), keeping its size and weight."""
    from dog_core.shapes import Box, Circle

    seen = -1
    for i, row in enumerate(rows):
        if row.kind == "avoid" and row.enabled:
            seen += 1
            if seen == k:
                term = parse_term(row.spec, DIMS_ANY)
                shape = term.shape
                if isinstance(shape, Circle):
                    moved = Circle(round(x, 3), round(y, 3), shape.r)
                else:
                    hw, hh = (shape.x1 - shape.x0) / 2, (shape.y1 - shape.y0) / 2
                    moved = Box(round(x - hw, 3), round(y - hh, 3), round(x + hw, 3), round(y + hh, 3))
                return rows[:i] + [replace(row, spec=replace(term, shape=moved).to_spec())] + rows[i + 1 :]
    raise IndexError(f"no obstacle {k}")


def without_obstacle(rows: list[TermRow], k: int) -> list[TermRow]:
    """The rows without the k-th enabled obstacle (the order `obstacles_of` gives)."""
    seen = -1
    for i, row in enumerate(rows):
        if row.kind == "avoid" and row.enabled:
            seen += 1
            if seen == k:
                return rows[:i] + rows[i + 1 :]
    raise IndexError(f"no obstacle {k}")


def with_waypoint(rows: list[TermRow], x: float, y: float) -> list[TermRow]:
    for k, row in enumerate(rows):
        if row.kind == "follow":
            spec = f"{row.spec}|{x:.3g} {y:.3g}"
            return rows[:k] + [replace(row, spec=spec)] + rows[k + 1 :]
    return rows + [TermRow(f"follow:path={x:.3g} {y:.3g}")]


def params_of(row: TermRow) -> str:
    """What follows `kind:` in the row's spec: the part its parameter box shows and edits."""
    return row.spec.split(":", 1)[1] if ":" in row.spec else ""


def with_params(rows: list[TermRow], k: int, params: str, dims: tuple[str, ...]) -> list[TermRow]:
    """Row k with its parameters replaced by typed text (its kind stays; raises DogError if bad).
    A `w=` in the text sets the row's weight; otherwise the weight stays."""
    row = rows[k]
    term = parse_term(f"{row.kind}:{params}" if params.strip() else row.kind, dims)
    typed = row_of(term)
    weight = typed.weight if "w=" in params.replace(" ", "") else row.weight
    return rows[:k] + [replace(row, spec=typed.spec, weight=weight)] + rows[k + 1 :]


def without_kind(rows: list[TermRow], kind: str) -> list[TermRow]:
    return [r for r in rows if r.kind != kind]
