"""Checkpoints: safetensors + JSON; corrupt, truncated, mismatched or missing files are named."""

from __future__ import annotations

import json

import pytest
import torch

from dog_core.errors import DogError
from dog_core.models.checkpoint import load_checkpoint, load_into, save_checkpoint
from dog_core.models.unet import TemporalUnet, UnetConfig
from dog_core.planning.planner import DiffusionPlanner

TINY = UnetConfig(dim=8, dim_mults=(1, 2), groups=4)


def write(tmp_path, config=TINY):
    model = TemporalUnet(config)
    meta = {
        "kind": "planner",
        "unet": config.to_dict(),
        "diffusion": {"n_steps": 10, "predict": "v", "clip_denoised": True},
        "normalizer": {"low": [0, 0, -5, -5], "high": [6, 6, 5, 5]},
        "horizon": 16,
        "stride": 2,
        "state_dims": ["x", "y", "vx", "vy"],
    }
    save_checkpoint(tmp_path, "planner", model.state_dict(), meta)
    return model


def test_round_trip_is_bit_exact(tmp_path):
    model = write(tmp_path)
    tensors, meta = load_checkpoint(tmp_path, "planner")
    assert meta["kind"] == "planner" and len(meta["weights_sha256"]) == 64
    for k, v in model.state_dict().items():
        assert torch.equal(v, tensors[k])
    assert not list(tmp_path.glob("*.tmp"))  # written atomically


def test_flipped_byte_is_caught(tmp_path):
    write(tmp_path)
    path = tmp_path / "planner.safetensors"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DogError, match=r"planner\.safetensors are corrupt"):
        DiffusionPlanner.load(tmp_path)


def test_truncated_file_is_caught(tmp_path):
    write(tmp_path)
    path = tmp_path / "planner.safetensors"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(DogError, match="corrupt or truncated"):
        DiffusionPlanner.load(tmp_path)


def test_corrupt_json_is_caught(tmp_path):
    write(tmp_path)
    (tmp_path / "planner.json").write_text("{not json")
    with pytest.raises(DogError, match=r"planner\.json is corrupt"):
        DiffusionPlanner.load(tmp_path)


def test_mismatched_architecture_is_caught(tmp_path):
    write(tmp_path)
    meta_path = tmp_path / "planner.json"
    meta = json.loads(meta_path.read_text())
    meta["unet"]["dim"] = 16
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DogError, match="does not match the model"):
        DiffusionPlanner.load(tmp_path)
    other = TemporalUnet(UnetConfig(dim=8, dim_mults=(1, 2, 4), groups=4))
    tensors, _ = load_checkpoint(tmp_path, "planner")
    with pytest.raises(DogError, match="missing"):
        load_into(other, tensors, tmp_path / "planner.safetensors")


def test_missing_checkpoint_says_how_to_make_one(tmp_path):
    with pytest.raises(DogError, match="missing; make it with `python -m dog_core train"):
        DiffusionPlanner.load(tmp_path / "nowhere", hint="python -m dog_core train --out x")


def test_wrong_kind_is_caught(tmp_path):
    model = TemporalUnet(UnetConfig(dim=8, dim_mults=(1, 2), groups=4))
    save_checkpoint(tmp_path, "planner", model.state_dict(), {"kind": "executor"})
    with pytest.raises(DogError, match="not a planner checkpoint"):
        DiffusionPlanner.load(tmp_path)
