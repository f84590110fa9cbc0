"""Checkpoints as safetensors (weights) plus JSON (everything else), never pickles.

`NAME.safetensors` holds tensors only; `NAME.json` holds the architecture, normaliser, stride,
dataset id and seed, training steps, code version and the weights file's SHA-256, so a flipped
byte is caught as surely as a truncated file. Every failure names the file and the problem.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from dog_core import __version__
from dog_core.errors import DogError

FORMAT_VERSION = 1


def code_version() -> str:
    """The package version, plus the git commit when run from a checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5
        )
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+g{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_checkpoint(directory: str | Path, name: str, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> Path:
    """Write NAME.safetensors and NAME.json atomically (temp file, then rename)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = directory / f"{name}.safetensors"
    tmp = weights.with_suffix(".safetensors.tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    meta = {**meta, "format_version": FORMAT_VERSION, "weights_sha256": _sha256(tmp), "weights_file": weights.name}
    meta_tmp = directory / f"{name}.json.tmp"
    meta_tmp.write_text(json.dumps(meta, indent=2, sort_keys=True))
    os.replace(tmp, weights)
    os.replace(meta_tmp, directory / f"{name}.json")
    return weights


def load_checkpoint(directory: str | Path, name: str, hint: str = "") -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read and verify NAME.safetensors + NAME.json; DogError naming the file on any problem."""
    directory = Path(directory)
    meta_path, weights = directory / f"{name}.json", directory / f"{name}.safetensors"
    for path in (meta_path, weights):
        if not path.is_file():
            raise DogError(f"checkpoint file {path} is missing" + (f"; make it with `{hint}`" if hint else ""))
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DogError(f"checkpoint metadata {meta_path} is corrupt: {e}") from None
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        raise DogError(f"checkpoint metadata {meta_path} is not a format-{FORMAT_VERSION} DOG checkpoint")
    digest = _sha256(weights)
    if digest != meta.get("weights_sha256"):
        raise DogError(
            f"checkpoint weights {weights} are corrupt or truncated (SHA-256 does not match {meta_path.name})"
        )
    try:
        tensors = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise DogError(f"checkpoint weights {weights} cannot be read: {e}") from None
    return tensors, meta


def load_into(module: torch.nn.Module, tensors: dict[str, torch.Tensor], path: Path) -> None:
    """Load a state dict, turning missing/unexpected keys or shape mismatches into one clear line."""
    own = module.state_dict()
    missing = sorted(set(own) - set(tensors))
    extra = sorted(set(tensors) - set(own))
    if missing or extra:
        raise DogError(
            f"checkpoint {path} does not match the model: "
            + (f"missing {missing[:3]}{'...' if len(missing) > 3 else ''} " if missing else "")
            + (f"unexpected {extra[:3]}{'...' if len(extra) > 3 else ''}" if extra else "")
        )
    for key, value in tensors.items():
        if own[key].shape != value.shape:
            raise DogError(
                f"checkpoint {path} does not match the model: {key} has shape {tuple(value.shape)}, "
                f"the model expects {tuple(own[key].shape)}"
            )
    module.load_state_dict(tensors)
