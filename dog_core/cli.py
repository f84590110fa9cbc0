"""`python -m dog_core <command>`: everything the playground does, headless.

Each command's flags are a typed dataclass (`dog_core.commands`), parsed by tyro; a flag left
out takes the world's default. A `DogError` (bad user input) is printed as one line
`error: ...` with exit code 2, never a traceback; Ctrl-C and SIGTERM exit with 130 after the
command has cleaned up after itself.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from dataclasses import fields

from dog_core.errors import DogError

AFTER_INTERRUPT = {
    "generate": "no dataset was written",
    "train": "rerun the same command to resume from the last periodic checkpoint",
    "evaluate": "no results were written; a --record file holds the episodes run so far",
}


def _tri_state_flags(argv: list[str], commands: dict) -> list[str]:
    """`--warm-start` / `--no-warm-start` for the optional booleans (None: the world's default),
    which tyro spells `--warm-start {None,True,False}`."""
    import typing

    optional = set()
    for cls, _ in commands.values():
        hints = typing.get_type_hints(cls)
        optional |= {f.name.replace("_", "-") for f in fields(cls) if hints[f.name] == (bool | None)}
    out = []
    for k, a in enumerate(argv):
        name = a[2:] if a.startswith("--") else None
        nxt = argv[k + 1] if k + 1 < len(argv) else None
        if name in optional and (nxt is None or nxt.startswith("--")):
            out += [a, "True"]
        elif name and name.startswith("no-") and name[3:] in optional:
            out += [f"--{name[3:]}", "False"]
        else:
            out.append(a)
    return out


def _description() -> str:
    from dog_core.worlds.registry import worlds

    families: dict[str, list[str]] = {}
    for w in worlds().values():
        names = families.setdefault(w.scene.family, [])
        names.extend(n for n in w.scenarios() if n not in names)
    scenes = ", ".join(worlds())
    scenarios = "; ".join(f"{f}: {', '.join(names)}" for f, names in families.items())
    return f"{__doc__.splitlines()[0]}\n\nscenes: {scenes}\nscenarios ({scenarios})"


def _raise_interrupt(signum, frame):  # SIGTERM behaves like Ctrl-C: clean up, then exit
    raise KeyboardInterrupt


def parse(argv: Sequence[str]):
    """The command's flags dataclass for `argv` (tyro exits on --help or a bad flag)."""
    import tyro

    from dog_core.commands import COMMANDS

    return tyro.extras.subcommand_cli_from_dict(
        {n: cls for n, (cls, _) in COMMANDS.items()},
        prog="python -m dog_core",
        description=_description(),
        args=_tri_state_flags(list(argv), COMMANDS),
    )


def main(argv: Sequence[str] | None = None) -> int:
    from dog_core.commands import COMMANDS

    argv = list(sys.argv[1:] if argv is None else argv)
    name = argv[0] if argv and argv[0] in COMMANDS else None
    try:
        args = parse(argv)
    except SystemExit as e:
        return int(e.code or 0)
    run = next(fn for cls, fn in COMMANDS.values() if isinstance(args, cls))
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return run(args)
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        after = AFTER_INTERRUPT.get(name or "", "nothing was written")
        print(f"\ninterrupted: {name} stopped; {after}", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
