"""Behaviour cloning: the reward table's baseline, a = MLP(s) regressed on the dataset's actions.

It sees exactly the data DOG sees, with no goal and no planning, so the table asks what planning
towards speed adds over imitating the data. Checkpoints are safetensors + JSON like the others.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from dog_core.errors import DogError
from dog_core.models.normalizer import LimitsNormalizer


@dataclass(frozen=True)
class BCConfig:
    """Sizes of the behaviour-cloning MLP."""

    state_dim: int = 11
    action_dim: int = 3
    hidden: int = 256
    layers: int = 2

    def __post_init__(self) -> None:
        if min(self.state_dim, self.action_dim, self.hidden, self.layers) < 1:
            raise DogError(f"invalid behaviour-cloning sizes: {self}")

    def to_dict(self) -> dict:
        return asdict(self)


class BCNet(nn.Module):
    """a = MLP(normalised s), unclipped."""

    def __init__(self, config: BCConfig) -> None:
        super().__init__()
        self.config = config
        dims = [config.state_dim] + [config.hidden] * config.layers
        layers: list[nn.Module] = []
        for d_in, d_out in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(d_in, d_out), nn.ReLU()]
        layers.append(nn.Linear(dims[-1], config.action_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return self.net(s)


class BCPolicy:
    """The trained MLP with its normaliser: physical states [E, D] in, actions in [-1, 1] out."""

    def __init__(self, model: BCNet, normalizer: LimitsNormalizer) -> None:
        self.model, self.normalizer = model.eval(), normalizer

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @torch.no_grad()
    def act(self, state: torch.Tensor) -> torch.Tensor:
        """Actions on `state`'s device (the network runs on its own: one transfer each way)."""
        out = self.model(self.normalizer.normalize(state.float().to(self.device))).clamp(-1.0, 1.0)
        return out.to(state.device)


def load_bc(directory: str | Path, hint: str = "", device: torch.device | str | None = None) -> BCPolicy:
    """The behaviour-cloning policy in `directory/bc.safetensors/.json`."""
    from dog_core.models.checkpoint import load_checkpoint, load_into

    tensors, meta = load_checkpoint(directory, "bc", hint=hint)
    meta_path = Path(directory) / "bc.json"
    if meta.get("kind") != "bc":
        raise DogError(f"{meta_path} is not a behaviour-cloning checkpoint (kind={meta.get('kind')!r})")
    try:
        config = BCConfig(**meta["bc"])
        normalizer = LimitsNormalizer.from_dict(meta["normalizer"])
    except (KeyError, TypeError, ValueError) as e:
        raise DogError(f"{meta_path} is missing or has a bad field: {e}") from None
    model = BCNet(config)
    load_into(model, tensors, Path(directory) / "bc.safetensors")
    return BCPolicy(model.to(device or "cpu"), normalizer)
