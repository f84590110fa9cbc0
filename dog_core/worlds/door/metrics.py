"""The door's measures of executed episodes: how far it opened, whether it stayed closed, whether
it held an asked angle, and D4RL's normalised return."""

from __future__ import annotations

import numpy as np

from dog_core.goals import parse_goal
from dog_core.goals.terms import Partial
from dog_core.planning.agent import Rollout
from dog_core.worlds.door.env import D4RL_DOOR_EXPERT, D4RL_DOOR_RANDOM, HINGE, LATCH, OPEN_AT, STATE_DIMS
from dog_core.worlds.door.scenarios import ANGLE_TOL

CLOSED_MAX = 0.1
"""rad: the largest hinge angle an episode may reach and still count as kept closed."""
HOLD_STEPS = 20
"""An angle is held when the hinge stays within `ANGLE_TOL` of it over the episode's last 20 steps."""


def normalized_return(ret: np.ndarray) -> np.ndarray:
    """D4RL's score: 100 (R - random) / (expert - random), with door-v1's reference returns."""
    return 100.0 * (np.asarray(ret, np.float64) - D4RL_DOOR_RANDOM) / (D4RL_DOOR_EXPERT - D4RL_DOOR_RANDOM)


def asked_angle(goal_spec: str) -> float | None:
    """The hinge angle a goal's `partial` term asks for, if it has one."""
    if not goal_spec:
        return None
    for term in parse_goal(goal_spec, STATE_DIMS).terms:
        if isinstance(term, Partial) and "hinge" in term.targets:
            return float(term.targets["hinge"])
    return None


def door_metrics(goal_spec: str, rollout: Rollout) -> dict:
    """Per episode and as rates: the hinge at the end and its peak, the latch's peak, opened (>= 1.35
    at the end), kept closed (<= 0.1 at every step), and, for a goal asking an angle, held."""
    hinge = rollout.states[..., HINGE]
    ends = np.array([h[np.isfinite(h)][-1] for h in hinge])
    last = np.stack([h[np.isfinite(h)][-HOLD_STEPS:] for h in hinge])
    per = {
        "hinge_end": ends,
        "hinge_max": np.nanmax(hinge, axis=1),
        "latch_max": np.nanmax(rollout.states[..., LATCH], axis=1),
        "opened": ends >= OPEN_AT,
        "kept_closed": np.nanmax(hinge, axis=1) <= CLOSED_MAX,
        "normalized_return": normalized_return(rollout.rewards.sum(axis=1)),
    }
    angle = asked_angle(goal_spec)
    out: dict = {"asked_angle": angle}
    if angle is not None:
        per["held"] = (np.abs(last - angle) <= ANGLE_TOL).all(axis=1)
        out["held_rate"] = float(per["held"].mean())
    out |= {
        "opened_rate": float(per["opened"].mean()),
        "kept_closed_rate": float(per["kept_closed"].mean()),
        "hinge_end_mean": float(ends.mean()),
        "hinge_end_std": float(ends.std()),
        "normalized_return_mean": float(per["normalized_return"].mean()),
        "per_episode": {k: np.asarray(v).tolist() for k, v in per.items()},
        "hinge_curves": np.nan_to_num(hinge, nan=-1.0).round(3).tolist(),
    }
    return out


def door_line(m: dict) -> str:
    held = "" if m.get("held_rate") is None else f"  held {m['asked_angle']:g} rad {100 * m['held_rate']:.0f}%"
    return (
        f"hinge at the end {m['hinge_end_mean']:.2f} +- {m['hinge_end_std']:.2f} rad  opened "
        f"{100 * m['opened_rate']:.0f}%  kept closed {100 * m['kept_closed_rate']:.0f}%{held}  "
        f"return {m['normalized_return_mean']:.1f}"
    )


def plot_door(results: list, path: str) -> None:
    """The paper's door panels as curves: every episode's hinge angle over time, one panel per
    scenario, the asked angle dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(3.2 * len(results), 3.2), sharey=True, squeeze=False)
    for ax, r in zip(axes[0], results):
        curves = np.asarray(r.metrics["hinge_curves"], dtype=float)
        curves[curves < -0.5] = np.nan
        t = np.arange(curves.shape[1])
        for c in curves:
            ax.plot(t, c, color="tab:blue", alpha=0.15, lw=0.8)
        ax.plot(t, np.nanmedian(curves, axis=0), color="k", lw=1.6, label="median")
        if r.metrics.get("asked_angle") is not None:
            ax.axhline(r.metrics["asked_angle"], color="tab:red", ls="--", lw=1)
        ax.axhline(OPEN_AT, color="tab:green", ls=":", lw=1)
        ax.set_title(r.scenario.name, fontsize=10)
        ax.set_xlabel("env step")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("door hinge angle (rad)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
