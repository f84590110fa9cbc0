"""Start the DOG playground: `python launch.py [--host 127.0.0.1] [--port 8080] [--scene maze2d-open]`."""

from __future__ import annotations

import argparse
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description="Start the DOG playground (a viser server).")
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default %(default)s)")
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--scene", default="maze2d-open")
    parser.parse_args()
    try:
        from playground.app import run  # noqa: F401  (arrives with the playground)
    except ImportError:
        print(
            "The browser playground is not built yet. Until it is, generate the offline dataset with:\n"
            "  python -m dog_core generate --scene maze2d-open --steps 1000000 --seed 0",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
