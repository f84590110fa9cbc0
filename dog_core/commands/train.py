"""`train`: a scene's planner and executor (or the behaviour-cloning baseline) from its dataset.

Under torchrun (`torchrun --nproc_per_node N -m dog_core train ...`) every process trains its share
of each batch with DistributedDataParallel (`dog_core.training.distributed`); rank 0 alone writes
the checkpoints and prints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from dog_core.commands.common import DeviceFlags, SceneFlags
from dog_core.errors import DogError
from dog_core.worlds.registry import get_scene, load_dataset


@dataclass
class Train(SceneFlags, DeviceFlags):
    """Train a scene's planner and executor."""

    out: str = ""
    """checkpoint directory (required; resumes if it holds a run)"""
    dataset_id: str | None = None
    """Minari dataset id, or ids joined by commas for their union (default: the scene's)"""
    executor_dataset_id: str | None = None
    """the executor's dataset, the same way (default: the scene's executor data where it records one
    and --dataset-id is not given, else the planner's)"""
    horizon: int | None = None
    """plan steps (default: the scene's)"""
    stride: int | None = None
    """env steps per plan step (default: the scene's)"""
    dim: int | None = None
    """planner U-Net channels at its first level (default 16)"""
    dim_mults: tuple[int, ...] | None = None
    """planner U-Net level widths (default 1 2 4)"""
    activation: Literal["mish", "silu"] | None = None
    """planner U-Net activation (default mish)"""
    known_prefix: int | None = None
    """train the planner to continue up to this many known past plan steps (default: the scene's, 0)"""
    planner_only: bool = False
    executor_only: bool = False
    baseline: bool = False
    """train only the behaviour-cloning baseline (bc.*; --executor-steps sets its steps)"""
    planner_steps: int | None = None
    """override the planner's training steps"""
    executor_steps: int | None = None
    """override the executor's training steps"""
    seed: int | None = None
    threads: int | None = None
    """torch threads"""
    quiet: bool = False


def configs(args: Train):
    """(the scene, the dataset id, the planner's, executor's and baseline's configs) the flags ask for."""
    from dog_core.training.train import BCTrainConfig, scene_defaults

    scene = get_scene(args.scene)
    dataset_id = args.dataset_id or scene.default_dataset_id
    common = {k: v for k, v in (("seed", args.seed), ("threads", args.threads)) if v is not None}
    planner_cfg, executor_cfg = scene_defaults(scene)
    p_loop = {**common, **({"steps": args.planner_steps} if args.planner_steps is not None else {})}
    e_loop = {**common, **({"steps": args.executor_steps} if args.executor_steps is not None else {})}
    shape = {k: v for k, v in (("horizon", args.horizon), ("stride", args.stride)) if v is not None}
    net = {
        k: v
        for k, v in (("dim", args.dim), ("dim_mults", args.dim_mults), ("activation", args.activation))
        if v is not None
    }
    if args.known_prefix is not None:
        horizon = shape.get("horizon", planner_cfg.horizon)
        if not 0 <= args.known_prefix < horizon - 1:
            raise DogError(f"--known-prefix must be in 0..{horizon - 2}, got {args.known_prefix}")
        shape["diffusion"] = replace(planner_cfg.diffusion, known_prefix=args.known_prefix)
    planner_cfg = replace(
        planner_cfg, loop=replace(planner_cfg.loop, **p_loop), unet=replace(planner_cfg.unet, **net), **shape
    )
    executor_cfg = replace(executor_cfg, loop=replace(executor_cfg.loop, **e_loop))
    bc_cfg = BCTrainConfig()
    return scene, dataset_id, planner_cfg, executor_cfg, replace(bc_cfg, loop=replace(bc_cfg.loop, **e_loop))


def executor_dataset_id(args: Train, scene, dataset_id: str) -> str:
    """The executor's data: `--executor-dataset-id`, else the scene's own executor data unless
    `--dataset-id` named other data, else the planner's."""
    if args.executor_dataset_id:
        return args.executor_dataset_id
    if args.dataset_id is None and scene.executor_dataset_id:
        return scene.executor_dataset_id
    return dataset_id


def run(args: Train) -> int:
    from dog_core.training.distributed import Placement

    if not args.out:
        raise DogError("train needs --out DIR (the checkpoint directory)")
    if args.planner_only + args.executor_only + args.baseline > 1:
        raise DogError("--planner-only, --executor-only and --baseline exclude each other")
    for flag, value in (("planner-steps", args.planner_steps), ("executor-steps", args.executor_steps)):
        if value is not None and value < 1:
            raise DogError(f"--{flag} must be >= 1, got {value}")
    if args.threads is not None and args.threads < 0:
        raise DogError(f"--threads must be >= 0 (0: torch's default), got {args.threads}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise DogError(f"--out {args.out} is a file; it must be the checkpoint folder")
    chosen = configs(args)
    placement = Placement.from_environment(args.device)
    try:
        return _train(args, *chosen, placement)
    finally:
        placement.close()


def _train(args: Train, scene, dataset_id, planner_cfg, executor_cfg, bc_cfg, placement) -> int:
    from dog_core.data.loader import union_of
    from dog_core.training.train import train_bc, train_executor, train_planner

    say = print if placement.is_main else (lambda *a, **k: None)
    where = f" on {placement.device}" + (f" x {placement.world_size} processes" if placement.distributed else "")
    loaded: dict[str, object] = {}

    def data(ids: str):
        if ids not in loaded:
            loaded[ids] = dataset = union_of([load_dataset(i.strip()) for i in ids.split(",") if i.strip()])
            say(
                f"dataset {dataset.dataset_id!r}: {dataset.num_episodes} episodes, {dataset.num_steps} steps "
                f"-> {args.out}{where}"
            )
        return loaded[ids]

    executor_ids = executor_dataset_id(args, scene, dataset_id)
    jobs = [
        ("planner", train_planner, planner_cfg, dataset_id),
        ("executor", train_executor, executor_cfg, executor_ids),
    ]
    if args.baseline:
        jobs = [("bc", train_bc, bc_cfg, dataset_id)]
    for name, train, cfg, ids in jobs:
        if (name == "planner" and args.executor_only) or (name == "executor" and args.planner_only):
            continue
        r = train(scene, data(ids), cfg, args.out, progress=not args.quiet, placement=placement)
        tail = r.losses[-100:]
        say(
            f"{name}: {r.steps} steps (resumed from {r.resumed_from}), {r.seconds:.0f} s, "
            f"final loss {sum(tail) / max(len(tail), 1):.4f}"
        )
    return 0
