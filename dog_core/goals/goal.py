"""A Goal is a weighted sum of terms (the paper's hybrid goal), built from one text spec.

Grammar (the same on the command line and in the UI), terms separated by `;`:

    reach:x=4,y=4[,at=any][,tol=0.5][,w=2]  goal as state (any subset of dims; at=any: closest step)
    partial:x=5[,tol=0.3]            some dims to values, the rest free
    path_length:sign=1[,every=4]     +1 stay close, -1 move far (also: stay_close, move_far);
                                     every=k: measured through every k-th plan step
    speed:sign=1                     +1 slow (stay close), -1 fast (move far), by the velocity dims
    direction:dx=1,dy=-1             head towards a direction
    avoid:circle,cx=3,cy=3,r=0.6[,form=paper][,w=5]     keep out of a region (also box,x0=..)
    follow:path=1 1|3 3|5 1          stay near a polyline
    maximize:vx / minimize:z         push one dim's mean up or down
    expr:mean(x) - 0.5*y[-1][,w=..]  any checked expression of the named dims

`w=` sets a term's weight (default 1).

Success comes from the goal: each term says how an executed trajectory satisfies it (reach:
within tol at some step; partial: within tol at the end; avoid: never inside the region;
direction: the end 1 m or more along the heading, within 45 degrees; above/below: 90% of the
steps inside), a goal succeeds when all its tested terms do, and an episode may end once every
terminal term (reach, partial) has held.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.goals.terms import (
    Avoid,
    Bound,
    Direction,
    Expr,
    Extremize,
    Follow,
    GoalTerm,
    Partial,
    PathLength,
    Reach,
    Speed,
)
from dog_core.shapes import parse_shape

Tensor = torch.Tensor
KINDS = (
    "reach",
    "partial",
    "path_length",
    "stay_close",
    "move_far",
    "speed",
    "direction",
    "avoid",
    "follow",
    "maximize",
    "minimize",
    "above",
    "below",
    "expr",
)


@dataclass
class Goal:
    """Terms with weights; energy = sum of weight * term energy."""

    terms: list[GoalTerm]

    @property
    def names(self) -> list[str]:
        """One unique name per term: its kind, numbered when repeated (avoid, avoid#2)."""
        seen: dict[str, int] = {}
        out = []
        for t in self.terms:
            kind = t.to_spec().split(":", 1)[0]
            seen[kind] = seen.get(kind, 0) + 1
            out.append(kind if seen[kind] == 1 else f"{kind}#{seen[kind]}")
        return out

    @property
    def needs_history(self) -> bool:
        return any(t.needs_history for t in self.terms)

    def term_energies(self, traj: Tensor, history: Tensor | None = None) -> dict[str, Tensor]:
        """Each term's unweighted energy [B]."""
        return {name: t.energy(traj, history) for name, t in zip(self.names, self.terms)}

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        """The weighted total [B] (zeros for an empty goal)."""
        total = torch.zeros(traj.shape[0], dtype=traj.dtype, device=traj.device)
        for t in self.terms:
            if t.weight != 0.0:
                total = total + t.weight * t.energy(traj, history)
        return total

    def excludes(self, traj: Tensor) -> Tensor:
        """Whether each plan [B, H, D] breaks any weighted term's hard limit (`GoalTerm.excludes`)."""
        out = torch.zeros(traj.shape[0], dtype=torch.bool, device=traj.device)
        for t in self.terms:
            if t.weight != 0.0 and (hit := t.excludes(traj)) is not None:
                out |= hit
        return out

    def to_spec(self) -> str:
        return " ; ".join(t.to_spec() for t in self.terms)

    def check_consistent(self) -> None:
        """Refuse, naming both, two weighted terms whose tests can never pass together: an `above`
        level over a `below` level of the same dim (each needs 90% of the steps on its side), or two
        `partial` targets of one dim further apart than their tolerances (both judged at the end)."""
        live = [t for t in self.terms if t.weight != 0.0]
        for i, a in enumerate(live):
            for b in live[i + 1 :]:
                why = _conflict(a, b) or _conflict(b, a)
                if why:
                    raise DogError(f"{a.to_spec()!r} and {b.to_spec()!r} can never both hold: {why}")

    @property
    def tested(self) -> bool:
        """Whether any weighted term has a pass/fail test (else the goal is measured, not passed)."""
        return any(t.weight != 0.0 and type(t).satisfied is not GoalTerm.satisfied for t in self.terms)

    def satisfied(self, states: np.ndarray) -> np.ndarray | None:
        """Whether each executed episode [E, T+1, D] met every term that has a pass/fail test;
        None where no term has one (a goal of measures only, or no goal)."""
        tests = [ok for t in self.terms if t.weight != 0.0 and (ok := t.satisfied(states)) is not None]
        return np.logical_and.reduce(tests) if tests else None

    def term_success(self, states: np.ndarray) -> dict[str, np.ndarray]:
        """Each tested term's per-episode pass/fail, by term name."""
        out = {}
        for name, t in zip(self.names, self.terms):
            if t.weight != 0.0 and (ok := t.satisfied(states)) is not None:
                out[name] = ok
        return out

    def arrival(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """A test of current states [E, D] that turns true once every terminal term has held (reach:
        at some step so far; partial: now, as its success is judged at the end), for ending episodes
        on arrival; None if the goal has no terminal term."""
        terminal = [t for t in self.terms if t.terminal and t.weight != 0.0]
        if not terminal:
            return None
        seen: list[np.ndarray | None] = [None] * len(terminal)

        def arrived(now: np.ndarray) -> np.ndarray:
            for k, t in enumerate(terminal):
                hit = t.satisfied_now(now)
                seen[k] = hit if seen[k] is None or t.judged_at_end else seen[k] | hit
            return np.logical_and.reduce(seen)

        return arrived


def _conflict(a: GoalTerm, b: GoalTerm) -> str | None:
    """Why terms a and b can never both be satisfied, or None (`Goal.check_consistent`)."""
    if isinstance(a, Bound) and isinstance(b, Bound) and a.dim == b.dim and a.sign > 0 > b.sign:
        if a.level > b.level:
            return f"{a.dim} cannot stay above {a.level:g} and below {b.level:g}"
    if isinstance(a, Partial) and isinstance(b, Partial):
        for dim in set(a.targets) & set(b.targets):
            gap = abs(a.targets[dim] - b.targets[dim])
            if gap > a.tolerance + b.tolerance:
                return f"the episode cannot end with {dim} at both {a.targets[dim]:g} and {b.targets[dim]:g}"
    return None


def _fields(kind: str, body: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for part in (p.strip() for p in body.split(",")):
        if not part:
            continue
        key, sep, value = part.partition("=")
        if not sep or not key.strip():
            raise DogError(f"goal term {kind!r}: field {part!r} is not of the form name=value")
        out[key.strip()] = value.strip()
    return out


def _number(kind: str, key: str, value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DogError(f"goal term {kind!r}: {key}={value!r} is not a number") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise DogError(f"goal term {kind!r}: {key}={value!r} is not finite")
    return v


def _check_keys(kind: str, fields: dict[str, str], allowed: set[str]) -> None:
    extra = sorted(set(fields) - allowed)
    if extra:
        raise DogError(f"goal term {kind!r}: unknown field {extra[0]!r}; allowed: {', '.join(sorted(allowed))}")


def parse_term(text: str, dims: tuple[str, ...]) -> GoalTerm:
    """One `kind:fields` term."""
    kind, _, body = text.strip().partition(":")
    kind = kind.strip().lower()
    if kind not in KINDS:
        raise DogError(f"unknown goal term {kind!r}; known: {', '.join(KINDS)}")
    if kind == "expr":
        expr, weight = body, 1.0
        head, sep, tail = body.rpartition(",")
        if sep and tail.strip().startswith("w=") and "=" not in tail.strip()[2:]:
            expr, weight = head, _number(kind, "w", tail.strip()[2:])
        return Expr(text=expr.strip(), dims=dims, weight=weight)
    if kind in ("maximize", "minimize"):
        parts = [p.strip() for p in body.split(",") if p.strip()]
        if not parts or "=" in parts[0]:
            raise DogError(f"goal term {kind!r} needs a dim name, e.g. {kind}:vx")
        fields = _fields(kind, ",".join(parts[1:]))
        _check_keys(kind, fields, {"w"})
        weight = _number(kind, "w", fields["w"]) if "w" in fields else 1.0
        return Extremize(dim=parts[0], sign=-1.0 if kind == "maximize" else 1.0, dims=dims, weight=weight)
    if kind == "avoid":
        parts = [p.strip() for p in body.split(",") if p.strip()]
        shape_parts = [p for p in parts if p.partition("=")[0].strip() not in ("w", "form", "margin")]
        fields = _fields(kind, ",".join(p for p in parts if p not in shape_parts))
        shape = parse_shape(",".join(shape_parts))
        return Avoid(
            shape=shape,
            form=fields.get("form", "smooth"),
            margin=_number(kind, "margin", fields["margin"]) if "margin" in fields else 0.1,
            dims=dims,
            weight=_number(kind, "w", fields["w"]) if "w" in fields else 1.0,
        )
    fields = _fields(kind, body)
    weight = _number(kind, "w", fields.pop("w")) if "w" in fields else 1.0
    if kind in ("above", "below"):
        if len(fields) != 1:
            raise DogError(f"goal term {kind!r} needs one dim=level, e.g. {kind}:z=1.25")
        ((dim, level),) = fields.items()
        return Bound(
            dim=dim, level=_number(kind, dim, level), sign=1.0 if kind == "above" else -1.0, dims=dims, weight=weight
        )
    if kind in ("reach", "partial"):
        at = fields.pop("at", "end")
        tol = _number(kind, "tol", fields.pop("tol")) if "tol" in fields else None
        targets = {k: _number(kind, k, v) for k, v in fields.items()}
        cls = Reach if kind == "reach" else Partial
        return cls(targets=targets, at=at, tol=tol, dims=dims, weight=weight)
    if kind in ("path_length", "stay_close", "move_far"):
        _check_keys(kind, fields, {"sign", "every"} if kind == "path_length" else {"every"})
        sign = {"stay_close": 1.0, "move_far": -1.0}.get(kind)
        if sign is None:
            sign = _number(kind, "sign", fields.get("sign", "1"))
        every = _number(kind, "every", fields.get("every", "1"))
        return PathLength(sign=sign, every=every, dims=dims, weight=weight)
    if kind == "speed":
        _check_keys(kind, fields, {"sign"})
        return Speed(sign=_number(kind, "sign", fields.get("sign", "1")), dims=dims, weight=weight)
    if kind == "direction":
        _check_keys(kind, fields, {"dx", "dy", "at"})
        return Direction(
            dx=_number(kind, "dx", fields.get("dx", "0")),
            dy=_number(kind, "dy", fields.get("dy", "0")),
            at=fields.get("at", "end"),
            dims=dims,
            weight=weight,
        )
    # follow
    _check_keys(kind, fields, {"path"})
    points = []
    for chunk in fields.get("path", "").split("|"):
        xy = chunk.split()
        if len(xy) != 2:
            raise DogError(f"goal term 'follow': point {chunk!r} must be two numbers 'x y'")
        points.append((_number(kind, "path", xy[0]), _number(kind, "path", xy[1])))
    return Follow(path=tuple(points), dims=dims, weight=weight)


def parse_goal(spec: str, dims: tuple[str, ...]) -> Goal:
    """A Goal from the text spec; an empty spec is the empty (unguided) goal."""
    parts = [p for p in (s.strip() for s in spec.split(";")) if p]
    return Goal([parse_term(p, dims) for p in parts])
