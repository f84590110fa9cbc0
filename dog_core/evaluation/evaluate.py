"""Run a scenario as closed-loop episodes in MuJoCo, in any world, and measure them.

`evaluate_scenario` runs E episodes of one scenario in lockstep (one batched planner call per
replan) with one of three methods: `guided` (the paper's guidance with the learned executor),
`rank` (unguided samples, best of N by energy: what guidance adds) and `pd` (guidance with the
world's hand-written controller, where it has one: what the learned executor adds). The world
adds its own measures (path length and endpoints in the maze; speed, height and falls for the
hopper) to the ones every world shares.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.planning.agent import Agent, AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.shapes import parse_shape
from dog_core.worlds.base import Scenario, World

if TYPE_CHECKING:
    from dog_core.recording import RerunRecorder

METHODS = ("guided", "rank", "pd")


@dataclass
class EvaluationResult:
    scenario: Scenario
    method: str
    rollout: Rollout
    metrics: dict


def scenario_agent_config(scenario: Scenario, base: AgentConfig, dims: tuple[str, ...], fixed: set[str]) -> AgentConfig:
    """`base` with the scenario's own agent settings, but for the fields in `fixed` (given on the
    command line for all). Held dims are named in a scenario and indices in the config."""
    own = {k: v for k, v in scenario.agent.items() if k not in fixed}
    if "held_dims" in own:
        own["held_dims"] = tuple(dims.index(d) for d in own["held_dims"])
    return replace(base, **own)


def latency_metrics(rollout: Rollout) -> dict:
    lat = np.array(rollout.plan_seconds) * 1000
    return {
        "plan_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
        "plan_latency_ms_p95": float(np.percentile(lat, 95)) if len(lat) else None,
    }


def evaluate_scenario(
    world: World,
    planner: DiffusionPlanner,
    executor,
    scenario: Scenario,
    episodes: int,
    settings: SamplerSettings,
    agent_config: AgentConfig,
    start: tuple[float, ...] | None = None,
    method: str = "guided",
    seed: int = 0,
    recorder: RerunRecorder | None = None,
) -> EvaluationResult:
    """E episodes of `scenario`; with a `recorder`, each is logged as `<scenario>/<method>/ep_NNN`."""
    if method not in METHODS:
        raise DogError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if episodes < 1:
        raise DogError(f"--episodes must be >= 1, got {episodes}")
    goal = parse_goal(scenario.goal, planner.state_dims)
    actor = executor
    if method == "pd":
        actor = world.pd_controller()
        if actor is None:
            raise DogError(f"--method pd: scene {world.scene.name!r} has no hand-written controller to compare with")
    if method == "rank":
        settings = replace(settings, scale=0.0)
    batch = world.episodes(episodes, seed, start, scenario.obstacles)
    agent = Agent(planner, actor, goal, settings, agent_config)
    done_fn = None
    if scenario.stop_on_success and scenario.success is not None:  # episodes end on arrival, like D4RL's maze2d
        test = scenario.success
        done_fn = lambda now: test(now[:, None, :])  # noqa: E731
    names = None
    if recorder is not None:
        names = [f"{scenario.name}/{method}/ep_{k:03d}" for k in range(episodes)]
        if scenario.obstacles:
            shapes = [parse_shape(o) for o in scenario.obstacles]
            recorder.log_obstacles(shapes, 0, episode=None, where=f"world/{scenario.name}/{method}/obstacles")
    rollout = agent.run(batch, seed=seed, done_fn=done_fn, observer=recorder, episode_names=names)
    metrics = {
        "goal": scenario.goal,
        "obstacles": list(scenario.obstacles),
        "method": method,
        "episodes": episodes,
        "success_definition": scenario.description,
        "obstacle_contact_rate": float(rollout.obstacle_contact.mean()),
        **latency_metrics(rollout),
        "plans_per_call": episodes * settings.samples,
        "guidance_scale": settings.scale,
        "warm_start": agent_config.warm_start,
        "lookahead": agent_config.lookahead,
        "replan_every": agent_config.replan_every,
        "held_dims": [planner.state_dims[d] for d in agent_config.held_dims],
        "max_steps": agent_config.max_steps,
    }
    if scenario.success is not None:
        ok = scenario.success(rollout.states)
        if scenario.obstacles:
            ok = ok & ~rollout.obstacle_contact
        metrics["success_rate"] = float(ok.mean())
    metrics |= world.metrics(scenario, rollout, batch)
    return EvaluationResult(scenario, method, rollout, metrics)
