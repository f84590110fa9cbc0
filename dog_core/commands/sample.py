"""`sample`: the planner's plan distribution from a start state, guided by a goal, to an .npz."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from dog_core.commands.common import DeviceFlags, LanguageFlags, SceneFlags, check_outputs, checkpoint_dir
from dog_core.errors import DogError
from dog_core.planning.guided import SamplerSettings
from dog_core.worlds.registry import get_world


@dataclass
class Sample(SceneFlags, DeviceFlags, LanguageFlags):
    """Sample the planner's plan distribution from a start."""

    out: str = ""
    """output .npz (required)"""
    start: tuple[float, float] | None = None
    """start position X Y (mazes; default: the world's start; the hopper starts standing)"""
    samples: int = SamplerSettings.samples
    seed: int = 0
    method: Literal["ddpm", "ddim"] = "ddpm"
    steps: int | None = None
    """reverse steps, evenly spaced (default 100, or all if fewer)"""
    goal: str | None = None
    """goal spec, e.g. 'reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.6'"""
    scale: float | None = None
    """guidance scale (default: the world's, 0.1)"""
    grad_norm: Literal["raw", "unit", "clip"] = "unit"
    checkpoint: str | None = None
    """checkpoint dir (default: the shipped one)"""


def run(args: Sample) -> int:
    from dog_core.goals import parse_goal
    from dog_core.planning.guided import sample_plans
    from dog_core.planning.planner import DiffusionPlanner

    if not args.out:
        raise DogError("sample needs --out FILE.npz")
    check_outputs(out=(args.out, "npz"))
    world = get_world(args.scene)
    scene = world.scene
    if args.samples < 1:
        raise DogError(f"--samples must be >= 1, got {args.samples}")
    start = world.start_state(args.start)
    spec, said = args.text_goal(world, args.goal, start=args.start)
    goal = parse_goal(spec or "", scene.state_dims)
    settings = replace(
        world.sampler_defaults(), samples=args.samples, method=args.method, steps=args.steps, grad_norm=args.grad_norm
    )
    if args.scale is not None:
        settings = replace(settings, scale=args.scale)
    directory, hint = checkpoint_dir(args.checkpoint, scene)
    planner = DiffusionPlanner.load(directory, hint=hint, device=args.torch_device())
    scene.check_model(directory, planner)
    plan = sample_plans(planner, goal, start, settings, seed=args.seed)
    plans = plan.plans[0]
    energies = {f"energy_{name}": values[0] for name, values in plan.terms.items()}
    try:
        np.savez(
            args.out,
            plans=plans,
            dims=np.array(planner.state_dims),
            stride=planner.stride,
            start=start,
            goal=goal.to_spec(),
            goal_text=said.text if said is not None else "",
            energy=plan.energy[0],
            valid=plan.valid[0],
            chosen=plan.chosen[0],
            **energies,
        )
    except OSError as e:
        raise DogError(f"cannot write {args.out}: {e.strerror}") from None
    print(
        f"wrote {args.out}: plans {plans.shape} ({', '.join(planner.state_dims)}), stride {planner.stride}, "
        f"goal {goal.to_spec() or '(none)'}, {plan.seconds:.2f} s ({args.method})"
    )
    return 0
