"""A behaviour policy on disk: `stem.safetensors` (its arrays) and `stem.json` (what they are and
where they came from), never a pickle. Shared by ARS's linear policy and SAC's MLP actor."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dog_core.errors import DogError


def write_policy_files(stem: str | Path, tensors: dict[str, np.ndarray], fmt: str, info: dict) -> None:
    from safetensors.numpy import save_file

    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(stem.with_suffix(".safetensors")), metadata={"format": fmt})
    stem.with_suffix(".json").write_text(json.dumps({"format": fmt, **info}, indent=2) + "\n")


def read_policy_files(stem: str | Path, fmt: str) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the JSON of a policy written in format `fmt`; a missing or corrupt file, or
    another format, is a one-line DogError."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    stem = Path(stem)
    st, js = stem.with_suffix(".safetensors"), stem.with_suffix(".json")
    for p in (st, js):
        if not p.is_file():
            raise DogError(f"policy file {p} not found")
    try:
        meta = json.loads(js.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DogError(f"policy file {js} is not valid JSON: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise DogError(f"policy file {js} is not a {fmt} file")
    try:
        tensors = load_file(str(st))
    except (SafetensorError, OSError, ValueError) as e:
        raise DogError(f"policy file {st} could not be read: {e}") from None
    return tensors, meta


def policy_format(stem: str | Path) -> str | None:
    """The format a policy's JSON names, or None when it cannot be read."""
    try:
        meta = json.loads(Path(stem).with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return meta.get("format") if isinstance(meta, dict) else None
