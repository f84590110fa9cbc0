"""Run scenarios as closed-loop episodes in MuJoCo and measure them like the paper's maze figure.

`evaluate_scenario` runs E episodes of one scenario from one start in lockstep (one batched
planner call per replan) with one of three methods: `guided` (the paper's guidance with the
learned executor), `rank` (unguided samples, best of N by energy: what guidance adds) and `pd`
(guidance with the PD controller: what the learned executor adds).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, replace

import numpy as np

from dog_core.envs.point_maze import PointMazeEnv
from dog_core.errors import DogError
from dog_core.evaluation.scenarios import Scenario
from dog_core.goals import parse_goal
from dog_core.models.executor import PDController
from dog_core.planning.agent import Agent, AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.recording import RerunRecorder
from dog_core.shapes import parse_shape

METHODS = ("guided", "rank", "pd")


@dataclass
class ScenarioResult:
    scenario: Scenario
    method: str
    rollout: Rollout
    metrics: dict


def path_lengths(states: np.ndarray) -> np.ndarray:
    """Executed xy path length per episode (NaN-padded states ignored)."""
    xy = states[:, :, :2]
    steps = np.linalg.norm(np.diff(xy, axis=1), axis=-1)
    return np.nansum(steps, axis=1)


def final_positions(states: np.ndarray) -> np.ndarray:
    """Each episode's last finite xy, [E, 2]."""
    last = np.array([np.max(np.nonzero(np.isfinite(s[:, 0]))[0]) for s in states])
    return states[np.arange(len(states)), last, :2]


def evaluate_scenario(
    planner: DiffusionPlanner,
    executor,
    layout,
    scenario: Scenario,
    episodes: int,
    start: tuple[float, float],
    settings: SamplerSettings,
    agent_config: AgentConfig,
    method: str = "guided",
    seed: int = 0,
    recorder: RerunRecorder | None = None,
) -> ScenarioResult:
    """E episodes of `scenario`; with a `recorder`, each is logged as `<scenario>/<method>/ep_NNN`."""
    if method not in METHODS:
        raise DogError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if episodes < 1:
        raise DogError(f"--episodes must be >= 1, got {episodes}")
    goal = parse_goal(scenario.goal, planner.state_dims)
    env = PointMazeEnv(layout, obstacles=list(scenario.obstacles))
    if method == "rank":
        settings = replace(settings, scale=0.0)
    actor = PDController() if method == "pd" else executor
    agent = Agent(planner, actor, env, goal, settings, agent_config)
    starts = np.tile(np.array(start, dtype=np.float64), (episodes, 1))
    done_fn = None
    if scenario.stop_on_success:  # episodes end on arrival, like D4RL's maze2d
        done_fn = lambda states: scenario.succeeded(states[:, :2])  # noqa: E731
    names = None
    if recorder is not None:
        names = [f"{scenario.name}/{method}/ep_{k:03d}" for k in range(episodes)]
        if scenario.obstacles:
            shapes = [parse_shape(o) for o in scenario.obstacles]
            recorder.log_obstacles(shapes, 0, episode=None, where=f"world/{scenario.name}/{method}/obstacles")
    rollout = agent.run(starts, seed=seed, done_fn=done_fn, recorder=recorder, episode_names=names)
    final = final_positions(rollout.states)
    lengths = path_lengths(rollout.states)
    lat = np.array(rollout.plan_seconds) * 1000
    metrics = {
        "goal": scenario.goal,
        "obstacles": list(scenario.obstacles),
        "method": method,
        "episodes": episodes,
        "start": list(start),
        "success_definition": scenario.success,
        "path_length_mean": float(lengths.mean()),
        "endpoint_mean": final.mean(axis=0).tolist(),
        "endpoint_std": final.std(axis=0).tolist(),
        "obstacle_contact_rate": float(rollout.obstacle_contact.mean()),
        "plan_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
        "plan_latency_ms_p95": float(np.percentile(lat, 95)) if len(lat) else None,
        "plans_per_call": episodes * settings.samples,
        "guidance_scale": settings.scale,
        "warm_start": agent_config.warm_start,
        "lookahead": agent_config.lookahead,
    }
    ok = scenario.succeeded(final)
    if ok is not None:
        if scenario.obstacles:
            ok = ok & ~rollout.obstacle_contact
        metrics["success_rate"] = float(ok.mean())
    if scenario.target is not None:
        metrics["final_distance_mean"] = float(np.linalg.norm(final - np.array(scenario.target), axis=1).mean())
    return ScenarioResult(scenario, method, rollout, metrics)


def plot_results(results: list[ScenarioResult], layout, path: str, drawn: int = 10) -> None:
    """The paper's figure: one panel per scenario, start star, drawn trajectories, endpoints in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Rectangle

    from dog_core.shapes import Circle, parse_shape

    n = len(results)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    for ax, res in zip(axes.flat, results):
        for i, j in zip(*layout.walls.nonzero()):
            ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, color="0.35"))
        for spec in res.scenario.obstacles:
            shape = parse_shape(spec)
            if isinstance(shape, Circle):
                ax.add_patch(CirclePatch((shape.cx, shape.cy), shape.r, color="tab:orange", alpha=0.7))
            else:
                ax.add_patch(
                    Rectangle(
                        (shape.x0, shape.y0), shape.x1 - shape.x0, shape.y1 - shape.y0, color="tab:orange", alpha=0.7
                    )
                )
        states = res.rollout.states
        for s in states[:drawn]:
            ax.plot(s[:, 0], s[:, 1], lw=1, alpha=0.8)
        final = final_positions(states)
        ax.scatter(final[:, 0], final[:, 1], s=8, c="red", zorder=3)
        ax.scatter([states[0, 0, 0]], [states[0, 0, 1]], marker="*", s=200, c="limegreen", edgecolors="k", zorder=4)
        rate = res.metrics.get("success_rate")
        title = res.scenario.name + (f" ({100 * rate:.0f}%)" if rate is not None else "")
        goal_text = "\n".join(textwrap.wrap(res.scenario.goal or "no goal", 48))
        ax.set_title(f"{title}\n{goal_text}", fontsize=8)
        rows_, cols_ = layout.shape
        ax.set_xlim(-0.5, rows_ - 0.5)
        ax.set_ylim(-0.5, cols_ - 0.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
