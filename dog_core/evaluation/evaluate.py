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
from dog_core.goals.obstacles import with_avoid_terms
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
    avoid_obstacles: bool = True,
    go_on: bool = False,
) -> EvaluationResult:
    """E episodes of `scenario`; with a `recorder`, each is logged as `<scenario>/<method>/ep_NNN`.

    Success is the goal's own test (`Goal.satisfied`), no contact with a solid obstacle, and no
    early end by the world (a fall). Each
    solid obstacle also becomes an avoid term with the world's margin and weight unless
    `avoid_obstacles` is off; an episode ends once its goal's terminal terms hold (an arrival)
    unless `go_on` or the world's episodes run their whole length (`Scene.ends_on_arrival`)."""
    if method not in METHODS:
        raise DogError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if episodes < 1:
        raise DogError(f"--episodes must be >= 1, got {episodes}")
    spec = scenario.goal
    if avoid_obstacles and scenario.obstacles:
        spec = with_avoid_terms(spec, scenario.obstacles, world.obstacle_avoid, planner.state_dims)
    goal = parse_goal(spec, planner.state_dims)
    actor = executor
    if method == "pd":
        actor = world.pd_controller()
        if actor is None:
            raise DogError(f"--method pd: scene {world.scene.name!r} has no hand-written controller to compare with")
    if method == "rank":
        settings = replace(settings, scale=0.0)
    batch = world.episodes(episodes, seed, start, scenario.obstacles)
    if not avoid_obstacles:  # the agent adds none either
        agent_config = replace(agent_config, obstacle_avoid=None)
    agent = Agent(planner, actor, goal, settings, agent_config)
    done_fn = None if go_on or not world.scene.ends_on_arrival else goal.arrival()
    names = None
    if recorder is not None:
        names = [f"{scenario.name}/{method}/ep_{k:03d}" for k in range(episodes)]
        if scenario.obstacles:
            shapes = [parse_shape(o) for o in scenario.obstacles]
            recorder.log_obstacles(shapes, 0, episode=None, where=f"world/{scenario.name}/{method}/obstacles")
    rollout = agent.run(batch, seed=seed, done_fn=done_fn, observer=recorder, episode_names=names)
    metrics = {
        "goal": goal.to_spec(),
        "obstacles": list(scenario.obstacles),
        "method": method,
        "episodes": episodes,
        "description": scenario.description,
        "ends_on_arrival": done_fn is not None,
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
    ok = goal.satisfied(rollout.states)
    if ok is not None:
        ok = ok & ~rollout.terminated  # the world ended the episode early (the hopper fell): no goal met
        if scenario.obstacles:
            ok = ok & ~rollout.obstacle_contact
        metrics["success_rate"] = float(ok.mean())
        metrics["term_success_rate"] = {k: float(v.mean()) for k, v in goal.term_success(rollout.states).items()}
        metrics["success"] = ok.tolist()
    metrics |= world.metrics(scenario, rollout, batch)
    return EvaluationResult(scenario, method, rollout, metrics)
