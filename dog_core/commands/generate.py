"""`generate`: write a scene's offline dataset (Minari), with its world's generator."""

from __future__ import annotations

from dataclasses import dataclass

from dog_core.commands.common import SceneFlags
from dog_core.errors import DogError
from dog_core.worlds.registry import get_world, worlds


@dataclass
class Generate(SceneFlags):
    """Write a scene's offline dataset (Minari; no goals stored)."""

    steps: int | None = None
    """env steps (default: mazes 1000000; hopper, halfcheetah, walker2d 200000 per level; door 300000)"""
    seed: int = 0
    """random seed"""
    dataset_id: str | None = None
    """Minari dataset id (default: the scene's, e.g. dog/maze2d-open-v0)"""
    action_noise: float | None = None
    """action noise std (default: mazes 0.5, hopper, halfcheetah, walker2d 0, door 0.02 and its executor's data 0.1)"""
    episode_steps: int | None = None
    """mazes: the episode length the stream is cut into (default 1000)"""
    level: str | None = None
    """hopper, halfcheetah, walker2d: medium, medium-replay, expert, medium-expert (hopper: also speeds, gaits);
    door: planner, executor; a comma list, or all (default all)"""
    policy: str | None = None
    """hopper, halfcheetah, walker2d: behaviour policy dir to record (default assets/policies/SCENE)"""
    policy_out: str | None = None
    """hopper, halfcheetah, walker2d: train a new behaviour policy (seeded by --seed) into this dir"""
    learner: str | None = None
    """halfcheetah, walker2d: ars or sac with --policy-out (default: walker2d sac, the others ars)"""
    ars_iterations: int | None = None
    """hopper, halfcheetah, walker2d: ARS updates with --policy-out"""
    sac_steps: int | None = None
    """walker2d (or --learner sac): SAC env steps with --policy-out (default 290000)"""
    tall_iterations: int | None = None
    """hopper: ARS updates fine-tuning the expert into the tall gait with --policy-out"""
    workers: int | None = None
    """hopper, halfcheetah, walker2d, door: rollout processes (default: the CPU count, at most 8)"""
    quiet: bool = False
    """no progress bar"""


def run(args: Generate) -> int:
    world = get_world(args.scene)
    if args.dataset_id is not None:
        for other in worlds().values():
            command = other.generate_command(args.dataset_id)
            if command is not None and other.scene.family != world.scene.family:
                raise DogError(
                    f"{args.dataset_id!r} is {other.scene.name}'s data, not {world.scene.name}'s: `{command}`"
                )
    world.generate(args, progress=not args.quiet)
    return 0
