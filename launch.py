"""Start the DOG playground: `python launch.py [--host 127.0.0.1] [--port 8080] [--scene S] [--record PATH.rrd] [--shadows]
[--llm-base-url URL --llm-model NAME]`.

The flags are `playground.app.PlaygroundConfig`'s fields, parsed by tyro (each default written once there).
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    import tyro

    from dog_core.errors import DogError
    from dog_core.worlds.registry import SCENES
    from playground.app import PlaygroundConfig, run

    cfg = tyro.cli(PlaygroundConfig, args=argv)
    try:
        cfg.check()  # --threads 0
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if cfg.scene not in SCENES:
        ready = [n for n, sc in SCENES.items() if (Path(sc.checkpoint_dir) / "planner.json").is_file()]
        others = [n for n in SCENES if n not in ready]
        print(
            f"error: unknown scene {cfg.scene!r}; with a checkpoint: {', '.join(ready) or 'none'}"
            + (f"; without one yet (train it first): {', '.join(others)}" if others else ""),
            file=sys.stderr,
        )
        return 2
    try:
        run(cfg)
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: cannot serve on {cfg.host}:{cfg.port}: {e.strerror or e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
