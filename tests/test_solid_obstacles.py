"""A solid obstacle in an episode's env reaches the planner as an avoid term through the agent, as
`--obstacle` and a drawn obstacle do, once per shape, and not when the config says none."""

from dataclasses import replace

import numpy as np

from dog_core.goals import parse_goal
from dog_core.goals.batch import GoalBatch
from dog_core.goals.obstacles import goal_with_avoid_terms
from dog_core.models.executor import load_executor
from dog_core.planning.agent import Agent
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.maze import PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from dog_core.worlds.registry import get_world

DIMS = ("x", "y", "vx", "vy")
BOX = "box,x0=3.5,y0=2.5,x1=4.5,y1=4.5"


def test_avoid_terms_are_added_once_per_shape_and_per_episode():
    goal = parse_goal("reach:x=5,y=3,at=any", DIMS)
    same = goal_with_avoid_terms(goal, [(BOX,), (BOX,)], "margin=0.25,w=20", DIMS)
    assert same.to_spec() == f"reach:x=5,y=3,at=any ; avoid:{BOX},margin=0.25,w=20"
    assert goal_with_avoid_terms(same, [(BOX,), (BOX,)], "margin=0.25,w=20", DIMS) is same  # already avoided
    assert goal_with_avoid_terms(goal, [(), ()], "margin=0.25,w=20", DIMS) is goal
    mixed = goal_with_avoid_terms(goal, [(BOX,), ()], "margin=0.25,w=20", DIMS)
    assert isinstance(mixed, GoalBatch) and [len(g.terms) for g in mixed.goals] == [2, 1]


def test_an_obstacle_set_through_the_envs_reset_options_is_avoided_by_the_agent():
    world = get_world("maze2d-open")
    planner = DiffusionPlanner.load(world.scene.checkpoint_dir)
    executor = load_executor(world.scene.checkpoint_dir)
    settings = replace(world.sampler_defaults(), samples=2, steps=2)
    config = replace(world.agent_defaults(), max_steps=2)
    assert config.obstacle_avoid == world.obstacle_avoid
    goal = parse_goal("reach:x=5,y=3,at=any", planner.state_dims)
    for avoid, want in ((config.obstacle_avoid, {"reach", "avoid"}), (None, {"reach"})):
        env = PointMazeEnv(world.layout)
        env.reset(options={"obstacles": [BOX], "start": [3.0, 3.0]})
        agent = Agent(planner, executor, goal, settings, replace(config, obstacle_avoid=avoid))
        rollout = agent.run(MazeEpisodes(env, np.array([[3.0, 3.0, 0.0, 0.0]])), keep_plans=True)
        assert set(rollout.plans[0].terms) == want
        assert agent.goal is goal  # the run's own goal; the agent's is left as it was
