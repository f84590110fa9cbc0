"""The maze's measures of executed episodes (path length, endpoints, distance to the target) and the
paper's maze figure."""

from __future__ import annotations

import textwrap

import numpy as np

from dog_core.planning.agent import Rollout
from dog_core.worlds.base import Scenario
from dog_core.worlds.maze.layouts import MazeLayout
from dog_core.worlds.maze.scenarios import final_positions


def path_lengths(states: np.ndarray) -> np.ndarray:
    """Executed xy path length per episode (NaN-padded states ignored)."""
    xy = states[:, :, :2]
    steps = np.linalg.norm(np.diff(xy, axis=1), axis=-1)
    return np.nansum(steps, axis=1)


def maze_metrics(scenario: Scenario, rollout: Rollout) -> dict:
    final = final_positions(rollout.states)
    out = {
        "start": rollout.states[0, 0, :2].astype(float).tolist(),
        "path_length_mean": float(path_lengths(rollout.states).mean()),
        "endpoint_mean": final.mean(axis=0).tolist(),
        "endpoint_std": final.std(axis=0).tolist(),
    }
    if scenario.target is not None:
        out["final_distance_mean"] = float(np.linalg.norm(final - np.array(scenario.target), axis=1).mean())
    return out


def maze_line(m: dict) -> str:
    rate = f"{100 * m['success_rate']:.0f}%" if "success_rate" in m else "-"
    return (
        f"success {rate:>5s}  path {m['path_length_mean']:.2f}  "
        f"end {np.round(m['endpoint_mean'], 2).tolist()} +- {np.round(m['endpoint_std'], 2).tolist()}  "
        f"contact {100 * m['obstacle_contact_rate']:.0f}%"
    )


def _draw_floor(ax, layout: MazeLayout, obstacles) -> None:
    """One panel's maze: walls grey, solid obstacles orange, axes fitted to the grid."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Rectangle

    from dog_core.shapes import Circle, parse_shape

    for i, j in zip(*layout.walls.nonzero()):
        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, color="0.35"))
    for spec in obstacles:
        s = parse_shape(spec)
        if isinstance(s, Circle):
            ax.add_patch(CirclePatch((s.cx, s.cy), s.r, color="tab:orange", alpha=0.7))
        else:
            ax.add_patch(Rectangle((s.x0, s.y0), s.x1 - s.x0, s.y1 - s.y0, color="tab:orange", alpha=0.7))
    rows, cols = layout.shape
    ax.set_xlim(-0.5, rows - 0.5)
    ax.set_ylim(-0.5, cols - 0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _panels(n: int, cols_max: int, size: tuple[float, float]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(1, min(n, cols_max))
    rows = max(1, (n + cols - 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), squeeze=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return plt, fig, axes


def plot_results(results: list, layout: MazeLayout, path: str, drawn: int = 10) -> None:
    """The paper's figure: one panel per scenario, start star, drawn trajectories, endpoints in red."""
    plt, fig, axes = _panels(len(results), 3, (4, 4))
    for ax, res in zip(axes.flat, results):
        _draw_floor(ax, layout, res.scenario.obstacles)
        states = res.rollout.states
        for s in states[:drawn]:
            ax.plot(s[:, 0], s[:, 1], lw=1, alpha=0.8)
        final = final_positions(states)
        ax.scatter(final[:, 0], final[:, 1], s=8, c="red", zorder=3)
        ax.scatter([states[0, 0, 0]], [states[0, 0, 1]], marker="*", s=200, c="limegreen", edgecolors="k", zorder=4)
        rate = res.metrics.get("success_rate")
        title = res.scenario.name + (f" ({100 * rate:.0f}%)" if rate is not None else "")
        goal_text = "\n".join(textwrap.wrap(res.metrics.get("goal") or "no goal", 48))  # as run: avoid terms too
        ax.set_title(f"{title}\n{goal_text}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_suite_failures(result, layout: MazeLayout, path: str, most: int = 12) -> None:
    """The failed cases of a suite (up to `most`): walls, obstacles, start (green), target (red
    cross), the executed path, each titled with its family and goal."""
    from dog_core.goals import parse_goal
    from dog_core.goals.terms import Reach

    failed = [k for k in range(len(result.cases)) if not result.success[k]][:most]
    plt, fig, axes = _panels(max(len(failed), 1), 4, (3.2, 3.4))
    for ax, k in zip(axes.flat, failed):
        case = result.cases[k]
        _draw_floor(ax, layout, case.obstacles)
        st = result.rollout.states[k]
        ax.plot(st[:, 0], st[:, 1], lw=1.2)
        ax.scatter([case.start[0]], [case.start[1]], marker="*", s=120, c="limegreen", edgecolors="k", zorder=4)
        for term in parse_goal(case.goal, ("x", "y", "vx", "vy")).terms:
            if type(term) is Reach:
                ax.scatter([term.targets["x"]], [term.targets["y"]], marker="x", s=80, c="red", zorder=4)
        contact = " (touched)" if result.contact[k] else ""
        ax.set_title(f"{case.family}{contact}\n" + "\n".join(textwrap.wrap(case.goal, 40)), fontsize=7)
    if not failed:
        axes.flat[0].axis("on")
        axes.flat[0].text(0.5, 0.5, "no failures", ha="center", va="center")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_protocol_failures(result, layout: MazeLayout, path: str, most: int = 12) -> None:
    """D4RL-protocol episodes that never came within 0.5 of their goal, else the lowest-scoring
    ones (up to `most`): walls, start (green), goal (red cross), the executed path."""
    order = np.argsort(result.returns, kind="stable")[:most]
    plt, fig, axes = _panels(len(order), 4, (3.2, 3.4))
    for ax, k in zip(axes.flat, order):
        _draw_floor(ax, layout, ())
        st = result.rollout.states[k]
        ax.plot(st[:, 0], st[:, 1], lw=1.2)
        start, goal = result.episodes.starts[k], result.episodes.targets[k]
        ax.scatter([start[0]], [start[1]], marker="*", s=120, c="limegreen", edgecolors="k", zorder=4)
        ax.scatter([goal[0]], [goal[1]], marker="x", s=80, c="red", zorder=4)
        ax.set_title(f"episode {k}: return {result.returns[k]:.0f}, score {result.scores[k]:.0f}", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
