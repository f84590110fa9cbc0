"""Diffuser's temporal U-Net over state sequences [batch, horizon, state_dim].

Conv1d residual blocks (GroupNorm + Mish) along the time axis, a sinusoidal diffusion-time
embedding added after the first conv of each block, down-sampling by strided conv and
up-sampling by transposed conv with skip connections. With `dim_mults=(1, 2, 4)` there are two
residual blocks per level: 6 on the way down, as in the paper's appendix (Diffuser's layout).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from dog_core.errors import DogError


@dataclass(frozen=True)
class UnetConfig:
    """Sizes of the temporal U-Net."""

    state_dim: int = 4
    dim: int = 32
    """Channels at the first level; level l has dim * dim_mults[l]."""
    dim_mults: tuple[int, ...] = (1, 2, 4)
    kernel_size: int = 5
    groups: int = 8
    """GroupNorm groups; must divide every level's channel count."""
    extra_inputs: int = 0
    """Input channels beyond the state (e.g. kinematic residuals); the output is the state."""
    activation: str = "mish"
    """'mish' (Diffuser's) or 'silu': SiLU's forward + backward costs ~5x less than Mish's here,
    and Mish was ~28% of a guided step through the network (docs/maze.md: "The fast planner")."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim_mults", tuple(int(m) for m in self.dim_mults))
        if self.state_dim < 1 or self.dim < 1 or not self.dim_mults or min(self.dim_mults) < 1:
            raise DogError(
                f"invalid U-Net sizes: state_dim {self.state_dim}, dim {self.dim} and dim_mults {self.dim_mults} "
                "must all be >= 1"
            )
        for m in self.dim_mults:
            if (self.dim * m) % self.groups:
                raise DogError(
                    f"GroupNorm groups={self.groups} must divide every level's channels (dim*mult={self.dim * m})"
                )
        if self.activation not in ACTIVATIONS:
            raise DogError(f"activation must be one of {tuple(ACTIVATIONS)}, got {self.activation!r}")
        if self.kernel_size % 2 == 0:
            raise DogError(f"kernel_size must be odd, got {self.kernel_size}")

    @property
    def widest(self) -> int:
        """Channels at the widest level."""
        return self.dim * max(self.dim_mults)

    @property
    def horizon_multiple(self) -> int:
        """Horizons must be divisible by this (one halving per level but the last)."""
        return 2 ** (len(self.dim_mults) - 1)

    def to_dict(self) -> dict:
        return asdict(self)


class Mish(nn.Module):
    """Mish, x tanh(softplus x). Training uses torch's kernel; inference the same function as
    x - 2x / (e^x (e^x + 2) + 2), one exp instead of three transcendentals: torch's mish costs
    ~6 ns per element on this CPU and was ~15% of a forward pass (same values to 2e-6)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training or torch.is_grad_enabled() and x.requires_grad:
            return F.mish(x)
        e = torch.exp(x.clamp(max=20.0))
        return x - 2 * x / (e * (e + 2) + 2)


ACTIVATIONS = {"mish": Mish, "silu": nn.SiLU}


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000) * torch.arange(half, device=t.device, dtype=torch.float32) / (half - 1))
        args = t.float()[:, None] * freqs[None, :]
        return torch.cat([args.sin(), args.cos()], dim=-1)


class ConvBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> the activation."""

    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int, act: type[nn.Module]) -> None:
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), act())


class ResidualTemporalBlock(nn.Module):
    """Two conv blocks; the time embedding is added after the first."""

    def __init__(self, c_in: int, c_out: int, embed_dim: int, kernel: int, groups: int, act: type[nn.Module]) -> None:
        super().__init__()
        self.block0 = ConvBlock(c_in, c_out, kernel, groups, act)
        self.block1 = ConvBlock(c_out, c_out, kernel, groups, act)
        self.time_mlp = nn.Sequential(act(), nn.Linear(embed_dim, c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, t_emb: torch.Tensor) -> torch.Tensor:
        out = self.block0(x) + self.time_mlp(t_emb)[:, :, None]
        return self.block1(out) + self.residual(x)


class TemporalUnet(nn.Module):
    """Maps (x [B, H, D], diffusion step t [B]) to a [B, H, D] prediction (epsilon or x0)."""

    def __init__(self, config: UnetConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        dims = [c.state_dim + c.extra_inputs] + [c.dim * m for m in c.dim_mults]
        embed = c.dim
        act = ACTIVATIONS[c.activation]
        self.time_embed = nn.Sequential(
            SinusoidalEmbedding(embed), nn.Linear(embed, embed * 4), act(), nn.Linear(embed * 4, embed)
        )
        k, g = c.kernel_size, c.groups
        n = len(c.dim_mults)
        self.downs = nn.ModuleList()
        for level, (d_in, d_out) in enumerate(zip(dims[:-1], dims[1:])):
            last = level == n - 1
            self.downs.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(d_in, d_out, embed, k, g, act),
                        ResidualTemporalBlock(d_out, d_out, embed, k, g, act),
                        nn.Conv1d(d_out, d_out, 3, stride=2, padding=1) if not last else nn.Identity(),
                    ]
                )
            )
        mid = dims[-1]
        self.mid1 = ResidualTemporalBlock(mid, mid, embed, k, g, act)
        self.mid2 = ResidualTemporalBlock(mid, mid, embed, k, g, act)
        self.ups = nn.ModuleList()
        for d_in, d_out in reversed(list(zip(dims[1:-1], dims[2:]))):
            self.ups.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(d_out * 2, d_in, embed, k, g, act),
                        ResidualTemporalBlock(d_in, d_in, embed, k, g, act),
                        nn.ConvTranspose1d(d_in, d_in, 4, stride=2, padding=1),
                    ]
                )
            )
        top = dims[1]  # the first level's channels, what the last up-sampling returns
        self.final = nn.Sequential(ConvBlock(top, top, k, g, act), nn.Conv1d(top, c.state_dim, 1))

    def forward(self, x: torch.Tensor, t: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        if extra is not None:
            x = torch.cat([x, extra], dim=-1)
        h = x.transpose(1, 2)  # [B, D, H]: convolve along time
        t_emb = self.time_embed(t)
        skips = []
        for res0, res1, down in self.downs:
            h = res1(res0(h, t_emb), t_emb)
            skips.append(h)
            h = down(h)
        h = self.mid2(self.mid1(h, t_emb), t_emb)
        for res0, res1, up in self.ups:
            h = torch.cat([h, skips.pop()], dim=1)
            h = up(res1(res0(h, t_emb), t_emb))
        return self.final(h).transpose(1, 2)
