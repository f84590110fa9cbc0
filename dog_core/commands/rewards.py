"""`rewards`: the D4RL-style reward table (DOG towards speed vs BC vs the dataset, per level), for
the worlds that have one."""

from __future__ import annotations

from dataclasses import dataclass, replace

from dog_core.commands.common import AgentFlags, DeviceFlags, SamplerFlags, check_outputs, write_json
from dog_core.errors import DogError
from dog_core.worlds.registry import get_world


@dataclass
class Rewards(DeviceFlags, SamplerFlags, AgentFlags):
    """Reward table: DOG towards speed vs BC vs the dataset, per level."""

    scene: str = "hopper"
    """a scene with a reward table (hopper, halfcheetah, walker2d)"""
    levels: str = "medium,medium-replay,medium-expert"
    """comma-separated levels"""
    episodes: int = 10
    seed: int = 0
    goal: str | None = None
    """DOG's goal (default: the world's reward goal)"""
    scale: float | None = None
    """guidance scale (default: the reward goal's)"""
    json: str | None = None


def run(args: Rewards) -> int:
    from dog_core.evaluation.evaluate import scenario_agent_config

    world = get_world(args.scene)
    check_outputs(json=(args.json, "json"))
    table = getattr(world, "reward_table", None)
    if table is None:
        raise DogError(f"scene {args.scene!r} has no reward table: its datasets record no rewards to score")
    levels = table.parse_levels(args.levels)
    goal = table.goal if args.goal is None else replace(table.goal, goal=args.goal)
    world.check_goal(goal.goal, ())  # a bad goal fails before anything loads
    device = args.torch_device()
    settings = goal.sampler(args.sampler(world.sampler_defaults()))
    if args.scale is not None:
        settings = replace(settings, scale=args.scale)
    base, fixed = args.agent(world.agent_defaults(), world.scene.state_dims)
    cfg = scenario_agent_config(goal, base, world.scene.state_dims, fixed)
    report = table.run(world, levels, args.episodes, settings, cfg, goal, args.seed, device=device)
    write_json(
        args.json,
        {
            "episodes": args.episodes,
            "goal": goal.goal,
            "settings": settings.__dict__,
            "agent": cfg.__dict__,
            "seed": args.seed,
            "levels": report,
        },
    )
    return 0
