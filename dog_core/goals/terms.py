"""Goal terms: differentiable energies of a plan batch [B, H, D] in physical units, lower is better.

Each term has a spec keyword (`kind`), a weight with slider bounds declared beside it (the way
MuJoCo MPC names its cost terms), its parameters, and `energy(traj, history=None) -> [B]`. Terms
name state dims (`x`, `vx`), resolved against the scene's state layout when built.
The paper's goal table maps to: goal as state -> `reach`; partial goal -> `partial`; relative goal
-> `path_length` (sign +1 stay close, -1 move far); non-specific goal -> `direction`,
`maximize`/`minimize`; a limit on one dim (the hopper's stay-up guard) -> `above`/`below`;
zero-shot new environment -> `avoid`; sequence goal -> `follow`;
anything else -> `expr`.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.shapes import Box, Circle, Shape

Tensor = torch.Tensor


def last_states(states: np.ndarray) -> np.ndarray:
    """Each episode's last executed state [E, D] from NaN-padded states [E, T+1, D]."""
    finite = np.isfinite(states[..., 0])
    last = np.where(finite.any(1), finite.shape[1] - 1 - np.argmax(finite[:, ::-1], axis=1), 0)
    return states[np.arange(len(states)), last]


def _index(dims: tuple[str, ...], name: str) -> int:
    if name not in dims:
        raise DogError(f"goal names state dim {name!r}, which this scene lacks; dims: {', '.join(dims)}")
    return dims.index(name)


def path_points(xy: Tensor) -> Tensor:
    """[B, H', K] a plan's points [B, H, K] and the points a quarter, half and three quarters of
    the way between each two, so a test of the points is a test of the path (a plan whose
    consecutive points lie either side of a thin wall crosses it)."""
    between = [xy[:, :-1] + f * (xy[:, 1:] - xy[:, :-1]) for f in (0.25, 0.5, 0.75)]
    return torch.cat([xy, *between], dim=1)


@dataclass
class GoalTerm(ABC):
    """Base: a named, weighted energy. Subclasses set `kind` and implement `energy`."""

    kind: ClassVar[str] = ""
    weight_bounds: ClassVar[tuple[float, float]] = (0.0, 10.0)
    needs_history: ClassVar[bool] = False
    terminal: ClassVar[bool] = False
    """An episode may end once every terminal term of its goal is satisfied (an arrival)."""
    judged_at_end: ClassVar[bool] = False
    """For a terminal term: whether it must hold at the moment of arrival (else: at some step so far)."""
    dims: tuple[str, ...] = field(repr=False, kw_only=True)
    weight: float = field(default=1.0, kw_only=True)

    def __post_init__(self) -> None:
        if not math.isfinite(self.weight):
            raise DogError(f"{self.kind}: weight must be finite, got {self.weight}")

    @abstractmethod
    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        """Energies [B] of plans `traj` [B, H, D]; `history` [T, D] is the executed path so far."""

    @abstractmethod
    def params_spec(self) -> str:
        """The term's parameters in the spec grammar (without kind and weight)."""

    def satisfied(self, states: np.ndarray) -> np.ndarray | None:
        """Whether each executed episode [E, T+1, D] (NaN after it ended) satisfied the term, or
        None where the term is a measure with no pass/fail (maximize, speed, follow, expr...)."""
        return None

    def excludes(self, traj: Tensor) -> Tensor | None:
        """Whether each plan [B, H, D] breaks a hard limit of the term (a plan to pass over when
        choosing which to follow), or None where the term has none."""
        return None

    def satisfied_now(self, states: np.ndarray) -> np.ndarray:
        """For a terminal term: whether each current state [E, D] satisfies it."""
        raise DogError(f"{self.kind} is not a terminal term: it has no arrival test")

    def to_spec(self) -> str:
        params = self.params_spec()
        w = "" if self.weight == 1.0 else f"w={self.weight:g}"
        body = ",".join(p for p in (params, w) if p)
        return f"{self.kind}:{body}" if body else self.kind


@dataclass
class Reach(GoalTerm):
    """Squared distance of the named dims to their targets: at the plan's end (`at=end`), its
    closest step (`at=any`: pass through it), or averaged over every step (`at=mean`: get there
    soon and stay, as D4RL's maze2d return, one point per step within 0.5, asks)."""

    kind: ClassVar[str] = "reach"
    terminal: ClassVar[bool] = True
    default_tol: ClassVar[float] = 0.5
    targets: dict[str, float] = field(default_factory=dict)
    at: str = "end"
    tol: float | None = None
    """Distance within which the named dims count as reached (default 0.5; partial: 0.3)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.targets:
            raise DogError(f"{self.kind} needs at least one dim=value, e.g. {self.kind}:x=4,y=4")
        if self.at not in ("end", "any", "mean"):
            raise DogError(f"{self.kind}: at must be 'end', 'any' or 'mean', got {self.at!r}")
        if self.tol is not None and not (self.tol > 0 and math.isfinite(self.tol)):
            raise DogError(f"{self.kind}: tol must be a positive distance, got {self.tol:g}")
        self._idx = [_index(self.dims, d) for d in self.targets]
        self._val = torch.tensor(list(self.targets.values()), dtype=torch.float32)
        self._metric: Callable[[Tensor], Tensor] | None = None
        self._blocked: Callable[[Tensor], Tensor] | None = None

    def with_metric(
        self, metric: Callable[[Tensor], Tensor], blocked: Callable[[Tensor], Tensor] | None = None
    ) -> Reach:
        """This term measuring its distance with `metric` (the named dims' values [..., K] -> the
        distance to the targets [...]; a maze's distance through its corridors) instead of the
        straight line, and, with `blocked` (the named dims' values [B, H, K] -> [B] bool), passing
        over plans whose path the metric's world blocks (a maze's walls). The success test stays
        the straight line within the tolerance."""
        term = copy.copy(self)
        term._metric, term._blocked = metric, blocked
        return term

    def excludes(self, traj: Tensor) -> Tensor | None:
        return None if self._blocked is None else self._blocked(traj[..., self._idx])

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        if self._metric is not None:
            sq = self._metric(traj[..., self._idx]) ** 2  # [B, H]
        else:
            sq = ((traj[..., self._idx] - self._val.to(traj)) ** 2).sum(-1)  # [B, H]
        if self.at == "mean":
            return sq.mean(dim=1)
        return sq[:, -1] if self.at == "end" else sq.min(dim=1).values

    def params_spec(self) -> str:
        s = ",".join(f"{k}={v:g}" for k, v in self.targets.items())
        s += "" if self.at == "end" else f",at={self.at}"
        return s + ("" if self.tol is None else f",tol={self.tol:g}")

    @property
    def tolerance(self) -> float:
        return self.default_tol if self.tol is None else self.tol

    def _distance(self, states: np.ndarray) -> np.ndarray:
        return np.linalg.norm(states[..., self._idx] - self._val.numpy(), axis=-1)

    def satisfied_now(self, states: np.ndarray) -> np.ndarray:
        return self._distance(states) < self.tolerance

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        """Reached: within the tolerance at some executed step."""
        return np.nan_to_num(self._distance(states), nan=np.inf).min(axis=1) < self.tolerance


@dataclass
class Partial(Reach):
    """Some dims to values, the rest free (the paper's partial goal, e.g. x -> 5 whatever y is).
    Satisfied when the dims are within the tolerance (0.3) at the episode's end."""

    kind: ClassVar[str] = "partial"
    default_tol: ClassVar[float] = 0.3
    judged_at_end: ClassVar[bool] = True
    """An arrival counts only while it holds (its test is the end state), not once it has held."""

    def satisfied_now(self, states: np.ndarray) -> np.ndarray:
        return self._distance(states) <= self.tolerance

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        return self.satisfied_now(last_states(states))


@dataclass
class PathLength(GoalTerm):
    """sign * the path length of the xy trace (history included): +1 stays close, -1 moves far.

    `every=k` measures the plan's trace through every k-th step only (and its last): a guided plan
    can lengthen its fine-grained path by zig-zagging from step to step without going anywhere,
    which the executor cannot follow; at k plan steps' resolution only real motion counts.
    """

    kind: ClassVar[str] = "path_length"
    needs_history: ClassVar[bool] = True
    sign: float = 1.0
    every: int = 1
    x: str = "x"
    y: str = "y"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sign not in (1.0, -1.0):
            raise DogError(f"path_length: sign must be 1 (stay close) or -1 (move far), got {self.sign:g}")
        if self.every != int(self.every) or not 1 <= self.every <= 64:
            raise DogError(f"path_length: every must be a whole number of plan steps in 1..64, got {self.every:g}")
        self.every = int(self.every)
        self._idx = [_index(self.dims, self.x), _index(self.dims, self.y)]

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        xy = traj[..., self._idx]
        keep = list(range(0, xy.shape[1], self.every))
        if keep[-1] != xy.shape[1] - 1:
            keep.append(xy.shape[1] - 1)
        xy = xy[:, keep]
        step = torch.sqrt(((xy[:, 1:] - xy[:, :-1]) ** 2).sum(-1) + 1e-9).sum(1)
        if history is not None and history.shape[-2] > 1:  # [T, D] shared or [B, T, D] per plan
            h = history[..., self._idx].to(traj.dtype)
            step = step + torch.sqrt(((h[..., 1:, :] - h[..., :-1, :]) ** 2).sum(-1) + 1e-9).sum(-1)
        return self.sign * step

    def params_spec(self) -> str:
        return f"sign={self.sign:g}" + (f",every={self.every}" if self.every != 1 else "")


@dataclass
class Speed(GoalTerm):
    """sign * the plan's mean speed from its velocity dims: +1 stays close (slow), -1 moves far.

    The path a plan covers is its speed times its duration; steering by the velocity channels
    instead of the position trace cannot be gamed by step-to-step jumps (a `move_far` plan at
    guidance scale 0.3 made a 118 m position trace in 64 steps while its velocities said 3.7 m/s),
    and the denoiser's kinematics bring the positions along with the velocities.
    """

    kind: ClassVar[str] = "speed"
    sign: float = 1.0
    vx: str = "vx"
    vy: str = "vy"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sign not in (1.0, -1.0):
            raise DogError(f"speed: sign must be 1 (slow: stay close) or -1 (fast: move far), got {self.sign:g}")
        self._idx = [_index(self.dims, self.vx), _index(self.dims, self.vy)]

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        v = traj[:, 1:, self._idx]  # step 0 is the measured start, which no plan can change
        return self.sign * torch.sqrt((v**2).sum(-1) + 1e-9).mean(1)

    def params_spec(self) -> str:
        return f"sign={self.sign:g}"


MIN_PROGRESS = 1.0
"""Metres a `direction` goal's end must lie along its heading from the start to count as done."""


@dataclass
class Direction(GoalTerm):
    """Minus the displacement from the plan's start along a direction (e.g. right-bottom): of its
    end (`at=end`), or averaged over every plan step (`at=mean`, which spreads the gradient over
    the whole plan instead of pulling on its last state alone)."""

    kind: ClassVar[str] = "direction"
    dx: float = 1.0
    dy: float = 0.0
    at: str = "end"
    x: str = "x"
    y: str = "y"

    def __post_init__(self) -> None:
        super().__post_init__()
        n = math.hypot(self.dx, self.dy)
        if not n > 0 or not math.isfinite(n):
            raise DogError(f"direction needs a non-zero finite (dx, dy), got ({self.dx}, {self.dy})")
        if self.at not in ("end", "mean"):
            raise DogError(f"direction: at must be 'end' or 'mean', got {self.at!r}")
        self._u = torch.tensor([self.dx / n, self.dy / n], dtype=torch.float32)
        self._idx = [_index(self.dims, self.x), _index(self.dims, self.y)]

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        xy = traj[..., self._idx]
        progress = ((xy - xy[:, :1]) * self._u.to(traj)).sum(-1)  # [B, H]
        return -(progress[:, -1] if self.at == "end" else progress.mean(1))

    def params_spec(self) -> str:
        return f"dx={self.dx:g},dy={self.dy:g}" + (",at=mean" if self.at == "mean" else "")

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        """Headed that way: the end at least `MIN_PROGRESS` m from the start along the heading and
        within 45 degrees of it."""
        d = last_states(states)[:, self._idx] - states[:, 0, self._idx]
        along = d @ self._u.numpy()
        return (along >= MIN_PROGRESS) & (along >= np.cos(np.pi / 4) * np.linalg.norm(d, axis=-1))


@dataclass
class Avoid(GoalTerm):
    """Keep the plan out of a circle or box, summed over plan steps.

    form=paper: the paper's -|x - x0| I(|x - x0| < sigma), sigma the circle's radius (for a box,
    the distance from its centre while inside it): a push outwards, zero outside.
    form=smooth (default): relu(margin - signed distance)^2, margin 0.1 (the ball's radius),
    which also keeps the ball's body clear of the region.
    """

    kind: ClassVar[str] = "avoid"
    weight_bounds: ClassVar[tuple[float, float]] = (0.0, 50.0)
    shape: Shape | None = None
    form: str = "smooth"
    margin: float = 0.1
    x: str = "x"
    y: str = "y"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.shape is None:
            raise DogError("avoid needs a shape, e.g. avoid:circle,cx=3,cy=3,r=0.6")
        if self.form not in ("smooth", "paper"):
            raise DogError(f"avoid: form must be 'smooth' or 'paper', got {self.form!r}")
        self._idx = [_index(self.dims, self.x), _index(self.dims, self.y)]

    def signed_distance(self, xy: Tensor) -> Tensor:
        s = self.shape
        if isinstance(s, Circle):
            return (
                torch.sqrt(((xy - torch.tensor([s.cx, s.cy], dtype=xy.dtype, device=xy.device)) ** 2).sum(-1) + 1e-12)
                - s.r
            )
        c = torch.tensor([(s.x0 + s.x1) / 2, (s.y0 + s.y1) / 2], dtype=xy.dtype, device=xy.device)
        h = torch.tensor([(s.x1 - s.x0) / 2, (s.y1 - s.y0) / 2], dtype=xy.dtype, device=xy.device)
        q = (xy - c).abs() - h
        outside = torch.sqrt((q.clamp(min=0) ** 2).sum(-1) + 1e-12) * (q.max(-1).values > 0)
        return outside + q.max(-1).values.clamp(max=0)

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        xy = traj[..., self._idx]
        sd = self.signed_distance(xy)
        if self.form == "smooth":
            return (torch.relu(self.margin - sd) ** 2).sum(1)
        s = self.shape
        centre = (s.cx, s.cy) if isinstance(s, Circle) else ((s.x0 + s.x1) / 2, (s.y0 + s.y1) / 2)
        dist = torch.sqrt(((xy - torch.tensor(centre, dtype=xy.dtype, device=xy.device)) ** 2).sum(-1) + 1e-12)
        return (-dist * (sd < 0)).sum(1)

    def excludes(self, traj: Tensor) -> Tensor:
        """Whether the plan's path enters the region: at its points or between them (a plan
        whose consecutive points lie either side of a thin wall crosses it)."""
        return (self.signed_distance(path_points(traj[..., self._idx])) < 0).any(dim=1)

    def params_spec(self) -> str:
        extra = "" if self.form == "smooth" else f",form={self.form}"
        extra += "" if self.margin == 0.1 else f",margin={self.margin:g}"
        return self.shape.to_spec() + extra

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        """Kept out: no executed position inside the region. (A solid obstacle's contact with the
        agent's body is the env's test, which evaluation adds.)"""
        xy = torch.from_numpy(np.nan_to_num(states[..., self._idx], nan=1e9).astype(np.float64))
        return (self.signed_distance(xy) > 0).all(dim=1).numpy()


@dataclass
class Follow(GoalTerm):
    """Mean squared distance of plan positions to a polyline (the paper's sequence goal)."""

    kind: ClassVar[str] = "follow"
    path: tuple[tuple[float, float], ...] = ()
    x: str = "x"
    y: str = "y"

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.path) < 1:
            raise DogError("follow needs at least one point, e.g. follow:path=1 1|3 3|5 1")
        self._idx = [_index(self.dims, self.x), _index(self.dims, self.y)]
        pts = torch.tensor(self.path, dtype=torch.float32)
        self._a = pts if len(pts) == 1 else pts[:-1]
        self._b = pts if len(pts) == 1 else pts[1:]

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        xy = traj[..., self._idx][:, :, None, :]  # [B, H, 1, 2]
        a, b = self._a.to(traj), self._b.to(traj)
        ab = b - a
        t = (((xy - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp(min=1e-12)).clamp(0, 1)
        nearest = a + t[..., None] * ab
        return ((xy - nearest) ** 2).sum(-1).min(-1).values.mean(1)

    def params_spec(self) -> str:
        return "path=" + "|".join(f"{x:g} {y:g}" for x, y in self.path)


@dataclass
class Extremize(GoalTerm):
    """maximize / minimize the plan's mean of one dim (faster = maximize vx)."""

    kind: ClassVar[str] = "maximize"
    dim: str = ""
    sign: float = -1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self._i = _index(self.dims, self.dim)

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        return self.sign * traj[..., self._i].mean(1)

    def to_spec(self) -> str:
        w = "" if self.weight == 1.0 else f",w={self.weight:g}"
        return f"{'maximize' if self.sign < 0 else 'minimize'}:{self.dim}{w}"

    def params_spec(self) -> str:
        return self.dim


BOUND_SHARE = 0.9
"""The share of executed steps an `above`/`below` goal must keep inside its level."""


@dataclass
class Bound(GoalTerm):
    """above / below: the plan's mean squared excess past a level of one dim, zero inside it.

    A guard rather than a pull: `above:z=1.25` costs nothing while the planned torso stays over
    1.25 m, so beside `maximize:vx` it keeps the hopper from trading its height for speed.
    """

    kind: ClassVar[str] = "above"
    weight_bounds: ClassVar[tuple[float, float]] = (0.0, 200.0)
    dim: str = ""
    level: float = 0.0
    sign: float = 1.0  # +1 above, -1 below

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sign not in (1.0, -1.0):
            raise DogError(f"bound: sign must be 1 (above) or -1 (below), got {self.sign:g}")
        self._i = _index(self.dims, self.dim)

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        return (torch.relu(self.sign * (self.level - traj[..., self._i])) ** 2).mean(1)

    def to_spec(self) -> str:
        w = "" if self.weight == 1.0 else f",w={self.weight:g}"
        return f"{'above' if self.sign > 0 else 'below'}:{self.params_spec()}{w}"

    def params_spec(self) -> str:
        return f"{self.dim}={self.level:g}"

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        """Kept inside: at least `BOUND_SHARE` of the executed steps on the asked side of the level."""
        v = states[..., self._i]
        steps = np.isfinite(v).sum(1)
        inside = np.nan_to_num(self.sign * (v - self.level), nan=-1.0) >= 0
        return inside.sum(1) >= BOUND_SHARE * np.maximum(steps, 1)


@dataclass
class Expr(GoalTerm):
    """A user-typed expression over the plan's named dims (checked, compiled, never eval'd)."""

    kind: ClassVar[str] = "expr"
    text: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        from dog_core.goals.expr import compile_expression

        self._fn: Callable[[Tensor], Tensor] = compile_expression(self.text, self.dims)

    def energy(self, traj: Tensor, history: Tensor | None = None) -> Tensor:
        return self._fn(traj)

    def params_spec(self) -> str:
        return self.text


__all__ = [
    "Avoid",
    "Bound",
    "Box",
    "Circle",
    "Direction",
    "Expr",
    "Extremize",
    "Follow",
    "GoalTerm",
    "PathLength",
    "Partial",
    "Reach",
]
