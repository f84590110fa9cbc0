"""The hopper's measures of executed episodes: speed, torso height, D4RL-normalised return, falls."""

from __future__ import annotations

import numpy as np

from dog_core.planning.agent import Rollout

D4RL_HOPPER_RANDOM = -20.272305
D4RL_HOPPER_EXPERT = 3234.3


HOPPER_REFS = (D4RL_HOPPER_RANDOM, D4RL_HOPPER_EXPERT)


def normalized_return(ret: np.ndarray | float, refs: tuple[float, float] = HOPPER_REFS) -> np.ndarray:
    """D4RL's score: 100 (R - random) / (expert - random), with `refs` = (random, expert)."""
    low, high = refs
    return 100.0 * (np.asarray(ret, dtype=np.float64) - low) / (high - low)


def episode_metrics(
    rollout: Rollout, x_travel: np.ndarray, dt: float, z_dim: int = 0, refs: tuple[float, float] = HOPPER_REFS
) -> dict[str, np.ndarray]:
    """Per episode: steps alive, forward speed (x travelled / time), mean torso height, return, fell."""
    steps = rollout.done_step.astype(np.float64)
    z = np.array([np.nanmean(s[: int(n) + 1, z_dim]) for s, n in zip(rollout.states, steps)])
    ret = rollout.rewards.sum(axis=1)
    return {
        "steps": steps,
        "speed": x_travel / np.maximum(steps * dt, dt),
        "height": z,
        "return": ret,
        "normalized_return": normalized_return(ret, refs),
        "fell": rollout.terminated.astype(np.float64),
    }


def summarize(per_episode: dict[str, np.ndarray]) -> dict:
    """Means and standard deviations of each per-episode metric, plus the lists themselves."""
    out: dict = {}
    for k, v in per_episode.items():
        out[f"{k}_mean"] = float(v.mean())
        out[f"{k}_std"] = float(v.std())
    out["fall_rate"] = out.pop("fell_mean")
    out.pop("fell_std")
    out["per_episode"] = {k: v.tolist() for k, v in per_episode.items()}
    return out


def plot_hopper(results: list, path: str) -> None:
    """The paper's panels: per scenario, the distributions of speed, torso height and normalised return."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("speed", "forward speed (m/s)"),
        ("height", "mean torso height z (m)"),
        ("normalized_return", "D4RL-normalised return"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    labels = [r.scenario.name for r in results]
    for ax, (key, title) in zip(axes, panels):
        data = [np.asarray(r.metrics["per_episode"][key]) for r in results]
        ax.boxplot(data, showmeans=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
