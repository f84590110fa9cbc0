"""Executors: turn the current state s and a waypoint s' into an action.

`MLPExecutor` is the paper's HER-style p_phi(a | s, s'), trained by regression on offline
(s, a, s') with s' taken Δ ~ Uniform(1..T_a) steps after s (Decision Diffuser's inverse dynamics
is Δ = 1). `PDController` is the point mass's hand-written alternative: a PD law on the waypoint's
position and velocity, D4RL's gains by default, so the two can be compared.

A guided plan can ask for a next state no trajectory in the data could reach in T_a steps (a
strong gradient moves waypoints faster than the dynamics allow). The MLP has never seen such a
pair and its action is then arbitrary, often pointing away from the waypoint. So the learned
executor first shrinks the step s' - s, direction kept, until every dim lies within the largest
change the training pairs show (`reach`, stored with the checkpoint): it then pushes towards the
waypoint as hard as the data ever did.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from dog_core.errors import DogError
from dog_core.models.normalizer import LimitsNormalizer


@dataclass(frozen=True)
class ExecutorConfig:
    """Sizes of the executor MLP and the reach of its training pairs."""

    state_dim: int = 4
    action_dim: int = 2
    hidden: int = 256
    layers: int = 3
    max_delta: int = 2
    """T_a: s' lies 1..T_a env steps after s in training."""

    def __post_init__(self) -> None:
        if min(self.state_dim, self.action_dim, self.hidden, self.layers, self.max_delta) < 1:
            raise DogError(f"invalid executor sizes: {self}")

    def to_dict(self) -> dict:
        return asdict(self)


class MLPExecutor(nn.Module):
    """a = MLP(normalised s, normalised s'), clipped to [-1, 1] when acting."""

    def __init__(self, config: ExecutorConfig) -> None:
        super().__init__()
        self.config = config
        dims = [2 * config.state_dim] + [config.hidden] * config.layers
        layers: list[nn.Module] = []
        for d_in, d_out in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(d_in, d_out), nn.Mish()]
        layers.append(nn.Linear(dims[-1], config.action_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, s: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """Both inputs normalised, [B, D]; returns unclipped actions [B, A]."""
        return self.net(torch.cat([s, s_next], dim=-1))


class LearnedExecutor:
    """The trained MLP with its normaliser: physical states in, clipped actions out."""

    def __init__(self, model: MLPExecutor, normalizer: LimitsNormalizer, reach: torch.Tensor | None = None) -> None:
        self.model = model.eval()
        self.normalizer = normalizer
        self.reach = reach
        """[D] the largest |s' - s| per dim among the training pairs; None: waypoints used as given."""

    @property
    def config(self) -> ExecutorConfig:
        return self.model.config

    def reachable(self, state: torch.Tensor, waypoint: torch.Tensor) -> torch.Tensor:
        """The waypoint moved towards the state along s' - s until the step is within `reach`; a dim
        the data never moved (reach 0) stays at the state's value."""
        if self.reach is None:
            return waypoint
        reach = self.reach.to(dtype=state.dtype, device=state.device)
        step = torch.where(reach > 0, waypoint - state, torch.zeros_like(state))
        over = (step.abs() / reach.clamp(min=torch.finfo(state.dtype).tiny)).amax(dim=-1, keepdim=True)  # > 1: too far
        return state + step / over.clamp(min=1.0)

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @torch.no_grad()
    def act(self, state: torch.Tensor, waypoint: torch.Tensor) -> torch.Tensor:
        """Actions [B, A] on `state`'s device; the network runs on its own (one transfer each way
        for the whole batch)."""
        home = state.device
        state, waypoint = state.float().to(self.device), waypoint.float().to(self.device)
        s = self.normalizer.normalize(state)
        w = self.normalizer.normalize(self.reachable(state, waypoint))
        return self.model(s, w).clamp(-1.0, 1.0).to(home)


def load_executor(directory: str | Path, hint: str = "", device: torch.device | str | None = None) -> LearnedExecutor:
    """The trained executor in `directory/executor.safetensors/.json`."""
    from dog_core.models.checkpoint import load_checkpoint, load_into

    tensors, meta = load_checkpoint(directory, "executor", hint=hint)
    meta_path = Path(directory) / "executor.json"
    if meta.get("kind") != "executor":
        raise DogError(f"{meta_path} is not an executor checkpoint (kind={meta.get('kind')!r})")
    try:
        config = ExecutorConfig(**meta["executor"])
        normalizer = LimitsNormalizer.from_dict(meta["normalizer"])
        reach = meta.get("reach")  # absent in checkpoints trained before it existed
        if reach is not None:
            reach = torch.tensor([float(r) for r in reach], dtype=torch.float32)
            if reach.shape != (config.state_dim,) or not bool(torch.isfinite(reach).all() and (reach >= 0).all()):
                raise ValueError(f"reach must be {config.state_dim} numbers >= 0, got {meta['reach']}")
    except (KeyError, TypeError, ValueError) as e:
        raise DogError(f"{meta_path} is missing or has a bad field: {e}") from None
    model = MLPExecutor(config)
    load_into(model, tensors, Path(directory) / "executor.safetensors")
    return LearnedExecutor(model.to(device or "cpu"), normalizer, reach)
