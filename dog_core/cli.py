"""`python -m dog_core <command>`: everything the playground does, headless.

Each subcommand is one function taking the parsed arguments. A `DogError` (bad user input) is
printed as one line `error: ...` with exit code 2, never a traceback; Ctrl-C and SIGTERM exit
with 130 after the command has cleaned up after itself.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence

from dog_core.errors import DogError


def _cmd_generate(args: argparse.Namespace) -> int:
    from dog_core.data.generate import (
        GenerateConfig,
        check_dataset_id_free,
        generate_stream,
        summarize,
        write_minari_dataset,
    )
    from dog_core.envs import get_layout
    from dog_core.scenes import get_scene

    scene = get_scene(args.scene)
    if scene.layout is None:
        raise DogError(f"scene {scene.name!r} has no maze data generator")
    config = GenerateConfig(
        steps=args.steps, seed=args.seed, action_noise=args.action_noise, episode_steps=args.episode_steps
    )
    dataset_id = args.dataset_id or scene.default_dataset_id
    check_dataset_id_free(dataset_id)
    layout = get_layout(scene.layout)
    t0 = time.perf_counter()
    stream = generate_stream(layout, config, progress=not args.quiet)
    elapsed = time.perf_counter() - t0
    episodes = stream.episodes(config.episode_steps)
    write_minari_dataset(
        dataset_id,
        scene,
        episodes,
        description=(
            f"{scene.name}: D4RL maze2d generation policy (shortest grid paths + PD, action noise "
            f"{config.action_noise}), {config.steps} steps, seed {config.seed}, episodes of "
            f"{config.episode_steps} steps cut from one continuous stream; no goals stored."
        ),
        algorithm_name="d4rl-maze2d-waypoint-controller",
    )
    print(f"wrote dataset {dataset_id!r} ({scene.name}, seed {config.seed})")
    for line in summarize(layout, stream, config.episode_steps).lines():
        print("  " + line)
    print(f"  generation speed: {config.steps / elapsed:,.0f} env steps/s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dog_core.scenes import DEFAULT_SCENE

    parser = argparse.ArgumentParser(prog="python -m dog_core", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    gen = sub.add_parser("generate", help="write a scene's offline dataset (Minari)")
    gen.add_argument("--scene", default=DEFAULT_SCENE, help="scene name (default %(default)s)")
    gen.add_argument("--steps", type=int, default=1_000_000, help="env steps (default %(default)s)")
    gen.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    gen.add_argument(
        "--dataset-id", default=None, help="Minari dataset id (default: the scene's, e.g. dog/maze2d-open-v0)"
    )
    gen.add_argument("--action-noise", type=float, default=0.5, help="action noise std (default %(default)s)")
    gen.add_argument("--episode-steps", type=int, default=1000, help="episode length (default %(default)s)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=_cmd_generate)
    return parser


def _raise_interrupt(signum, frame):  # SIGTERM behaves like Ctrl-C: clean up, then exit
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return args.func(args)
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\ninterrupted: {args.command} stopped; nothing half-written was left", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
