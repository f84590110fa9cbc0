"""Which torch device a command's networks run on: `--device auto|cpu|cuda|cuda:N|mps`.

MuJoCo always steps on the CPU; the planner, executor, normaliser, guidance and goal energies run
on the device picked here, with one host-device transfer per batched replan or env step. `auto`
takes CUDA when torch sees a GPU and the CPU otherwise (MPS only when asked: it has no float64,
which some goal checks use). A device that is not there is refused in one line.
"""

from __future__ import annotations

import torch

from dog_core.errors import DogError

DEVICE_HELP = "auto (CUDA when there, else the CPU), cpu, cuda, cuda:N or mps"


def resolve_device(name: str = "auto", local_rank: int | None = None) -> torch.device:
    """The torch device `name` names, checked to exist; `local_rank` (torchrun's) picks the GPU
    of a process when `name` is `auto` or `cuda` and CUDA is there."""
    text = (name or "auto").strip().lower()
    if text == "auto":
        text = "cuda" if torch.cuda.is_available() else "cpu"
    if text == "cpu":
        return torch.device("cpu")
    if text == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise DogError("--device mps: no Apple MPS device is available here; use --device cpu or auto")
        return torch.device("mps")
    if text == "cuda" or text.startswith("cuda:"):
        index_text = text[5:] if text.startswith("cuda:") else None
        if index_text is not None and not index_text.isdigit():
            raise DogError(f"--device {name!r}: a CUDA device is cuda or cuda:N with N a number")
        if not torch.cuda.is_available():
            built = f"torch {torch.__version__}, " + ("built with CUDA" if torch.version.cuda else "a CPU-only build")
            raise DogError(f"--device {name}: no CUDA device is available here ({built}); use --device cpu or auto")
        count = torch.cuda.device_count()
        index = int(index_text) if index_text is not None else (local_rank or 0)
        if index >= count:
            raise DogError(f"--device {name}: this machine has {count} CUDA device(s), cuda:0..cuda:{count - 1}")
        return torch.device("cuda", index)
    raise DogError(f"unknown --device {name!r}; use {DEVICE_HELP}")
