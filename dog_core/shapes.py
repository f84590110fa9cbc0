"""2D shapes in world coordinates: circles and axis-aligned boxes.

One shape type serves both the physics (solid obstacles added to the maze at reset) and, later,
the goals (regions an `avoid` term keeps plans out of), so a user draws a region once and it means
the same thing to both. The text form is the CLI/UI grammar:
`circle,cx=3,cy=3,r=0.7` and `box,x0=2,y0=2,x1=3,y1=4`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dog_core.errors import DogError


@dataclass(frozen=True)
class Circle:
    """A disc of radius `r` centred at (cx, cy)."""

    cx: float
    cy: float
    r: float

    def __post_init__(self) -> None:
        _check_finite(self, (self.cx, self.cy, self.r))
        if self.r <= 0:
            raise DogError(f"circle radius must be positive, got r={self.r}")

    def distance(self, x: float, y: float) -> float:
        """Signed distance from (x, y) to the boundary: negative inside."""
        return math.hypot(x - self.cx, y - self.cy) - self.r

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return self.cx - self.r, self.cy - self.r, self.cx + self.r, self.cy + self.r

    def to_spec(self) -> str:
        return f"circle,cx={self.cx:g},cy={self.cy:g},r={self.r:g}"


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle with corners (x0, y0) and (x1, y1), x0 < x1 and y0 < y1."""

    x0: float
    y0: float
    x1: float
    y1: float

    def __post_init__(self) -> None:
        _check_finite(self, (self.x0, self.y0, self.x1, self.y1))
        if not (self.x0 < self.x1 and self.y0 < self.y1):
            raise DogError(f"box needs x0 < x1 and y0 < y1, got x0={self.x0}, x1={self.x1}, y0={self.y0}, y1={self.y1}")

    def distance(self, x: float, y: float) -> float:
        """Signed distance from (x, y) to the boundary: negative inside."""
        cx, cy = (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2
        hx, hy = (self.x1 - self.x0) / 2, (self.y1 - self.y0) / 2
        dx, dy = abs(x - cx) - hx, abs(y - cy) - hy
        outside = math.hypot(max(dx, 0.0), max(dy, 0.0))
        return outside + min(max(dx, dy), 0.0)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return self.x0, self.y0, self.x1, self.y1

    def to_spec(self) -> str:
        return f"box,x0={self.x0:g},y0={self.y0:g},x1={self.x1:g},y1={self.y1:g}"


Shape = Circle | Box

_FIELDS: dict[str, tuple[type, tuple[str, ...]]] = {
    "circle": (Circle, ("cx", "cy", "r")),
    "box": (Box, ("x0", "y0", "x1", "y1")),
}


def parse_shape(spec: str) -> Shape:
    """Parse `circle,cx=..,cy=..,r=..` or `box,x0=..,y0=..,x1=..,y1=..` (any order of fields)."""
    parts = [p.strip() for p in spec.strip().split(",") if p.strip()]
    if not parts:
        raise DogError("empty shape spec; expected e.g. circle,cx=3,cy=3,r=0.7")
    kind = parts[0].lower()
    if kind not in _FIELDS:
        raise DogError(f"unknown shape {parts[0]!r} in {spec!r}; expected 'circle' or 'box'")
    cls, names = _FIELDS[kind]
    values: dict[str, float] = {}
    for part in parts[1:]:
        key, sep, raw = part.partition("=")
        key = key.strip()
        if not sep:
            raise DogError(f"shape field {part!r} in {spec!r} is not of the form name=value")
        if key not in names:
            raise DogError(f"unknown field {key!r} for {kind} in {spec!r}; fields: {', '.join(names)}")
        try:
            values[key] = float(raw)
        except ValueError:
            raise DogError(f"field {key}={raw!r} in {spec!r} is not a number") from None
    missing = [n for n in names if n not in values]
    if missing:
        raise DogError(f"{kind} spec {spec!r} is missing {', '.join(missing)}")
    return cls(**values)


def _check_finite(shape: object, values: tuple[float, ...]) -> None:
    if not all(math.isfinite(v) for v in values):
        raise DogError(f"{type(shape).__name__.lower()} has a non-finite coordinate: {values}")
