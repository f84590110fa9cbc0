"""How a plan distribution is drawn so that its shape reads at a glance, for every world's view.

Sixty-four plans in one colour each cover the floor and hide where the distribution goes. So a
plan's brightness follows its rank (the lowest-energy plans in full colour, the rest faded into
the floor), the best few are drawn again thicker, the chosen plan thickest, the endpoints as a
soft density instead of dots, and the unguided fan from the same noise, on request, in grey.
Colours still say energy (viridis: yellow low, purple high); `legend` says so on the page.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dog_core.recording import energy_colors


@dataclass(frozen=True)
class FanStyle:
    """What the fan looks like; the views draw with `FAN_STYLE`."""

    faint: float = 0.18
    """Opacity of the worst-ranked plan (the best has 1); faded linearly in rank between them."""
    best: int = 8
    """How many of the lowest-energy plans are drawn again, thicker and in full colour."""
    thin: float = 0.012
    """Width (world units, metres) of every plan's line."""
    thick: float = 0.03
    """Width of the best plans' lines."""
    chosen: float = 0.07
    """Width of the chosen plan's line, the one the agent follows."""
    unguided_rgb: tuple[int, int, int] = (35, 35, 35)
    """The unguided overlay's grey. The page shows line colours brighter than their values (it
    treats them as linear light), so this reads as a mid grey over the floor."""
    density_px: int = 128
    """Pixels along the longer side of the endpoint density image."""
    density_sigma: float = 0.18
    """Gaussian width (metres) each endpoint is spread over."""
    density_rgb: tuple[int, int, int] = (255, 110, 40)
    """The density's colour; its opacity says how many endpoints land there."""
    density_gamma: float = 0.7
    """Opacity = (density / its peak) ** gamma: below 1 a few endpoints together still show."""

    def __post_init__(self) -> None:
        if not (0.0 <= self.faint <= 1.0) or self.best < 0 or self.density_px < 8 or self.density_sigma <= 0:
            raise ValueError(f"bad fan style: {self}")


FAN_STYLE = FanStyle()


def set_visible(handles, visible: bool) -> None:
    """Show or hide scene nodes, skipping any removed since (the overlay turned off)."""
    for handle in handles:
        try:
            handle.visible = visible
        except Exception:  # noqa: BLE001 - a node removed since
            pass


def plans_and_energy(plan) -> tuple[np.ndarray, np.ndarray]:
    """The first start's plans [N, H, D] and energies [N] of a `Plan`."""
    return plan.plans[0], plan.energy[0]


def segment_colors(colors: np.ndarray, per_plan: int) -> np.ndarray:
    """[N, 3] plan colours -> [N * per_plan, 2, 3] colours of each plan's segments' two ends."""
    return np.repeat(colors[:, None, None, :], per_plan, axis=1).repeat(2, axis=2).reshape(-1, 2, 3)


def ranks(energy: np.ndarray) -> np.ndarray:
    """Each plan's rank by energy, 0 = lowest; non-finite energies (invalid plans) rank last."""
    e = np.where(np.isfinite(energy), energy, np.inf)
    order = np.argsort(e, kind="stable")
    r = np.empty(len(e), dtype=np.int64)
    r[order] = np.arange(len(e))
    return r


def rank_opacity(energy: np.ndarray, style: FanStyle = FAN_STYLE) -> np.ndarray:
    """[N] opacity in [faint, 1]: 1 for the best plan, `faint` for the worst."""
    n = len(energy)
    if n <= 1:
        return np.ones(n, np.float32)
    return (1.0 - (1.0 - style.faint) * ranks(energy) / (n - 1)).astype(np.float32)


def best_plans(energy: np.ndarray, style: FanStyle = FAN_STYLE) -> np.ndarray:
    """Indices of the `style.best` lowest-energy valid plans, best first."""
    finite = np.flatnonzero(np.isfinite(energy))
    return finite[np.argsort(energy[finite], kind="stable")][: style.best]


def fan_colors(energy: np.ndarray, background: tuple[int, int, int], style: FanStyle = FAN_STYLE) -> np.ndarray:
    """[N, 3] uint8: each plan's energy colour blended over `background` by its rank opacity (a
    line-segments node has no per-line alpha, so the fade is mixed into the colour). The
    background is the floor's own vertex colour: the page shows both through the same mapping."""
    alpha = rank_opacity(energy, style)[:, None]
    rgb = energy_colors(energy).astype(np.float32)
    return np.round(alpha * rgb + (1.0 - alpha) * np.asarray(background, np.float32)).astype(np.uint8)


def endpoint_density(
    ends: np.ndarray, bounds: tuple[float, float, float, float], style: FanStyle = FAN_STYLE
) -> np.ndarray:
    """An RGBA image [rows, cols, 4] (row = y, col = x, from `bounds`' minimum corner) of the plan
    endpoints `ends` [N, 2], each spread as a Gaussian; the densest pixel is nearly opaque."""
    x0, y0, x1, y1 = bounds
    px = max(x1 - x0, y1 - y0) / style.density_px
    cols, rows = max(1, round((x1 - x0) / px)), max(1, round((y1 - y0) / px))
    xs = x0 + (np.arange(cols) + 0.5) * (x1 - x0) / cols
    ys = y0 + (np.arange(rows) + 0.5) * (y1 - y0) / rows
    ends = ends[np.isfinite(ends).all(axis=1)]
    gx = np.exp(-0.5 * ((xs[None] - ends[:, :1]) / style.density_sigma) ** 2)  # [N, cols]
    gy = np.exp(-0.5 * ((ys[None] - ends[:, 1:2]) / style.density_sigma) ** 2)  # [N, rows]
    density = gy.T @ gx  # [rows, cols]: the sum over endpoints of a separable Gaussian
    peak = float(density.max()) if density.size else 0.0
    alpha = (density / peak) ** style.density_gamma if peak > 0 else density
    image = np.zeros((rows, cols, 4), np.uint8)
    image[..., :3] = style.density_rgb
    image[..., 3] = np.round(235 * alpha).astype(np.uint8)
    return image


def legend(energy: np.ndarray, unguided: bool, what: str = "plans", style: FanStyle = FAN_STYLE) -> str:
    """The legend's markdown: what the colours, brightness and widths mean, with this fan's energies."""
    finite = energy[np.isfinite(energy)]
    if not len(finite):
        return "no plan has a finite energy"
    lines = [
        f"**colour = energy** of each of the {len(energy)} {what}: yellow {finite.min():.3g} (low, good) "
        f"... purple {finite.max():.3g} (high)",
        f"**bright and thick** = the {min(style.best, len(finite))} lowest-energy; faint = the rest, by rank",
        "**white, thickest** = the chosen plan (followed)",
    ]
    if what == "plans":
        lines.append("**orange haze** = where the plans end")
    if unguided:
        lines.append("**grey** = the unguided fan from the same noise (the goal removed)")
    return "  \n".join(lines)
