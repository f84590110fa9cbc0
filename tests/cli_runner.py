"""`python -m dog_core ARGS` run inside the test's own process: the CLI's `main`, its exit code
and its stdout and stderr, as `subprocess.run` would give them, without the ~5 s a new interpreter
spends importing torch, MuJoCo and viser. Tests that need a real process (signals, the entry
point itself) start one."""

from __future__ import annotations

import io
import os
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass


@dataclass
class CliResult:
    returncode: int
    stdout: str
    stderr: str


def run_dog(*args: str, env: dict[str, str] | None = None) -> CliResult:
    """main(args) with `env` (if given) as the whole environment for the call."""
    from dog_core.cli import main

    out, err = io.StringIO(), io.StringIO()
    saved = dict(os.environ)
    try:
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with redirect_stdout(out), redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        if env is not None:
            os.environ.clear()
            os.environ.update(saved)
    return CliResult(int(code), out.getvalue(), err.getvalue())
