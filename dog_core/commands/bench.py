"""`bench`: replan latency and closed-loop success of the paper-faithful sampler against the fast ones."""

from __future__ import annotations

from dataclasses import dataclass

from dog_core.commands.common import DeviceFlags, SceneFlags, check_outputs, load_models
from dog_core.errors import DogError
from dog_core.worlds.registry import get_world


@dataclass
class Bench(SceneFlags, DeviceFlags):
    """Replan latency and success: the paper-faithful sampler vs the fast ones."""

    checkpoint: str | None = None
    episodes: int = 100
    """closed-loop episodes per fast configuration"""
    reference_episodes: int = 20
    """episodes for the (slow) reference"""
    replans: int = 30
    """replans timed per configuration"""
    threads: int = 0
    """torch threads (default: torch's)"""
    json: str | None = None
    tiny: bool = False
    """a seconds-long smoke run (the test suite's)"""


TINY = dict(
    episodes=2,
    reference_episodes=2,
    samples=4,
    replans=2,
    reference_replans=2,
    scaling_repeats=1,
    max_steps=12,
    eval_samples=2,  # the closed-loop success runs took most of what was left
    full_chain=False,  # the literal 1000-step chain took most of the smoke run's time
)


def run(args: Bench) -> int:
    from dog_core.evaluation.bench import format_tables, run_bench, write_json

    world = get_world(args.scene)
    check_outputs(json=(args.json, "json"))
    _, planner, executor = load_models(args.checkpoint, world.scene, args.torch_device())
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    sizes = (
        TINY
        if args.tiny
        else dict(episodes=args.episodes, reference_episodes=args.reference_episodes, replans=args.replans)
    )
    report = run_bench(world, planner, executor, **sizes, progress=lambda line: print(line, flush=True))
    print()
    print(format_tables(report))
    if args.json:
        try:
            write_json(report, args.json)
        except OSError as e:
            raise DogError(f"cannot write {args.json}: {e}") from None
    return 0
