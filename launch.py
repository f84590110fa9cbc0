"""Start the DOG playground: `python launch.py [--host 127.0.0.1] [--port 8080] [--record PATH.rrd] [--shadows]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description="Start the DOG playground (a viser server).")
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default %(default)s; 0.0.0.0 for all)")
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--scene", default="maze2d-open")
    parser.add_argument(
        "--checkpoint",
        default=None,
        help="checkpoint dir (default: the scene's shipped one for the playground; maze2d-open: its fast planner)",
    )
    parser.add_argument("--record", default=None, metavar="PATH.rrd", help="record the whole session to a rerun file")
    parser.add_argument("--rollouts-dir", default="rollouts", help="where every UI rollout is written (%(default)s)")
    parser.add_argument("--recordings-dir", default="recordings", help="where the Record toggle writes (%(default)s)")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads for planning (default: one per core but one, left to the browser)",
    )
    parser.add_argument(
        "--shadows", action="store_true", help="let the lights cast shadows (costly on a page without a GPU)"
    )
    args = parser.parse_args()
    if args.threads is not None and args.threads < 1:
        print(f"error: --threads must be >= 1, got {args.threads}", file=sys.stderr)
        return 2
    from dog_core.errors import DogError
    from dog_core.scenes import SCENES
    from playground.app import PlaygroundConfig, run

    if args.scene not in SCENES:
        ready = [n for n, sc in SCENES.items() if (Path(sc.checkpoint_dir) / "planner.json").is_file()]
        others = [n for n in SCENES if n not in ready]
        print(
            f"error: unknown scene {args.scene!r}; with a checkpoint: {', '.join(ready) or 'none'}"
            + (f"; without one yet (train it first): {', '.join(others)}" if others else ""),
            file=sys.stderr,
        )
        return 2
    try:
        run(
            PlaygroundConfig(
                host=args.host,
                port=args.port,
                scene=args.scene,
                checkpoint=args.checkpoint,
                record=args.record,
                rollouts_dir=args.rollouts_dir,
                recordings_dir=args.recordings_dir,
                threads=args.threads,
                shadows=args.shadows,
            )
        )
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: cannot serve on {args.host}:{args.port}: {e.strerror or e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
