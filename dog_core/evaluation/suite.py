"""Run a generated suite of held-out cases as one batch: every case its own start, goal and
obstacles, all planned in one sampler call per replan, measured by each goal's own test.

A world that has a generator (`World.suite_cases`) draws the cases from a seed; every case runs
with the world's default sampler and agent (no case has settings of its own), one episode each.
Reported per family: success (the goal's test, and no contact with a solid obstacle) and contact
(the share of episodes that touched one).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dog_core.goals import parse_goal
from dog_core.goals.batch import GoalBatch
from dog_core.goals.obstacles import with_avoid_terms
from dog_core.planning.agent import Agent, AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import World


@dataclass
class SuiteResult:
    cases: list
    goals: list[str]
    rollout: Rollout
    success: np.ndarray
    contact: np.ndarray

    def by_family(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        for fam in dict.fromkeys(c.family for c in self.cases):
            idx = [k for k, c in enumerate(self.cases) if c.family == fam]
            out[fam] = {
                "cases": len(idx),
                "success_rate": float(self.success[idx].mean()),
                "contact_rate": float(self.contact[idx].mean()),
            }
        return out

    def report(self) -> dict:
        cases = [
            c.to_dict() | {"goal_run": g, "success": bool(s), "contact": bool(t), "steps": int(n)}
            for c, g, s, t, n in zip(self.cases, self.goals, self.success, self.contact, self.rollout.done_step)
        ]
        return {"families": self.by_family(), "cases": cases}


def run_suite(
    world: World,
    planner: DiffusionPlanner,
    executor,
    cases: list,
    settings: SamplerSettings,
    agent_config: AgentConfig,
    seed: int = 0,
    avoid_obstacles: bool = True,
) -> SuiteResult:
    """Every case as one episode, all in one batch."""
    dims = planner.state_dims
    specs = [
        with_avoid_terms(c.goal, c.obstacles, world.obstacle_avoid, dims) if avoid_obstacles else c.goal for c in cases
    ]
    goal = GoalBatch([parse_goal(s, dims) for s in specs])
    batch = world.suite_episodes(cases)
    if not avoid_obstacles:  # the agent adds none either
        agent_config = replace(agent_config, obstacle_avoid=None)
    agent = Agent(planner, executor, goal, settings, agent_config)
    rollout = agent.run(batch, seed=seed, done_fn=goal.arrival())
    solid = np.array([bool(c.obstacles) for c in cases])
    contact = rollout.obstacle_contact & solid
    ok = goal.satisfied(rollout.states) & ~contact & ~rollout.terminated
    return SuiteResult(cases, specs, rollout, ok, contact)
