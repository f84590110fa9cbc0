"""Gaussian diffusion over normalised state sequences, conditioned by inpainting plan step 0.

Cosine noise schedule (Nichol & Dhariwal), x0-, epsilon- or v-prediction, ancestral DDPM sampling
over all steps and deterministic DDIM over any sub-sequence. `x0_hat` is Tweedie's estimate
(x_n - sqrt(1 - abar_n) * eps_hat) / sqrt(abar_n), or the network's output when it predicts x0:
the denoised estimate that training-free guidance differentiates a goal through (the paper
writes the forward-noising formula there by mistake; see ../shared/DESIGN.md). The current state
conditions the plan by overwriting plan step 0 at every reverse step, and in training.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from dog_core.errors import DogError

PREDICTIONS = ("x0", "epsilon", "v")


@dataclass(frozen=True)
class DiffusionConfig:
    """Noise schedule and what the network predicts."""

    n_steps: int = 100
    """Diffusion steps N of the training schedule (DDPM samples all of them)."""
    predict: str = "v"
    """What the network predicts: 'x0' (Diffuser's maze2d choice), 'epsilon', or 'v'
    (sqrt(abar) eps - sqrt(1 - abar) x0, Salimans & Ho 2022): x0's accuracy at high noise and
    epsilon's precision at low noise. The shipped model uses 'v': x0-prediction left 0.054 m of
    step-to-step position jitter in plans after 12k steps (the data's own is 0.003 m)."""
    clip_denoised: bool = True
    """Clip x0_hat to the normalised range [-1, 1] while sampling."""

    def __post_init__(self) -> None:
        if self.n_steps < 2:
            raise DogError(f"diffusion needs at least 2 steps, got n_steps={self.n_steps}")
        if self.predict not in PREDICTIONS:
            raise DogError(f"predict must be one of {PREDICTIONS}, got {self.predict!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def cosine_alphas_cumprod(n_steps: int, s: float = 0.008) -> torch.Tensor:
    """abar_n for n = 0..N-1 from the cosine schedule, betas capped at 0.999."""
    t = torch.linspace(0, n_steps, n_steps + 1, dtype=torch.float64)
    f = torch.cos(((t / n_steps) + s) / (1 + s) * math.pi / 2) ** 2
    abar = f / f[0]
    betas = (1 - abar[1:] / abar[:-1]).clamp(max=0.999)
    return torch.cumprod(1 - betas, dim=0)


class GaussianDiffusion(nn.Module):
    """The schedule's buffers and the training loss and reverse steps that use them."""

    def __init__(self, config: DiffusionConfig) -> None:
        super().__init__()
        self.config = config
        abar = cosine_alphas_cumprod(config.n_steps)
        abar_prev = torch.cat([torch.ones(1, dtype=abar.dtype), abar[:-1]])
        betas = 1 - abar / abar_prev
        post_var = betas * (1 - abar_prev) / (1 - abar)
        buffers = {
            "abar": abar,
            "abar_prev": abar_prev,
            "sqrt_abar": abar.sqrt(),
            "sqrt_1m_abar": (1 - abar).sqrt(),
            "post_coef_x0": betas * abar_prev.sqrt() / (1 - abar),
            "post_coef_xt": (1 - abar_prev) * (1 - betas).sqrt() / (1 - abar),
            "post_log_var": torch.log(torch.cat([post_var[1:2], post_var[1:]])),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value.float(), persistent=False)

    @property
    def n_steps(self) -> int:
        return self.config.n_steps

    # -- training ----------------------------------------------------------------------------
    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Forward noising: x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise."""
        return self.sqrt_abar[t][:, None, None] * x0 + self.sqrt_1m_abar[t][:, None, None] * noise

    def loss(self, model: nn.Module, x0: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Mean squared error of the network's target on steps 1..H-1 (step 0 is inpainted)."""
        b = x0.shape[0]
        t = torch.randint(0, self.n_steps, (b,), generator=generator)
        noise = torch.randn(x0.shape, generator=generator)
        x_t = self.q_sample(x0, t, noise)
        x_t[:, 0] = x0[:, 0]
        pred = model(x_t, t)
        if self.config.predict == "x0":
            target = x0
        elif self.config.predict == "epsilon":
            target = noise
        else:
            target = self.sqrt_abar[t][:, None, None] * noise - self.sqrt_1m_abar[t][:, None, None] * x0
        return (pred[:, 1:] - target[:, 1:]).pow(2).mean()

    # -- sampling ----------------------------------------------------------------------------
    def x0_hat(self, model: nn.Module, x_t: torch.Tensor, t: int) -> torch.Tensor:
        """The denoised estimate of x_0 from x_t at step t (differentiable through the model)."""
        tt = torch.full((x_t.shape[0],), t, dtype=torch.long)
        out = model(x_t, tt)
        if self.config.predict == "x0":
            return out
        if self.config.predict == "v":
            return self.sqrt_abar[t] * x_t - self.sqrt_1m_abar[t] * out
        return (x_t - self.sqrt_1m_abar[t] * out) / self.sqrt_abar[t]

    def ddpm_step(self, x_t: torch.Tensor, x0: torch.Tensor, t: int, generator: torch.Generator | None) -> torch.Tensor:
        """Ancestral step t -> t-1 from the posterior q(x_{t-1} | x_t, x0_hat)."""
        mean = self.post_coef_x0[t] * x0 + self.post_coef_xt[t] * x_t
        if t == 0:
            return mean
        noise = torch.randn(x_t.shape, generator=generator)
        return mean + (0.5 * self.post_log_var[t]).exp() * noise

    def ddim_step(self, x_t: torch.Tensor, x0: torch.Tensor, t: int, t_prev: int) -> torch.Tensor:
        """Deterministic DDIM step t -> t_prev (t_prev = -1 means the clean sample)."""
        if t_prev < 0:
            return x0
        eps = (x_t - self.sqrt_abar[t] * x0) / self.sqrt_1m_abar[t]
        return self.sqrt_abar[t_prev] * x0 + self.sqrt_1m_abar[t_prev] * eps

    def timesteps(self, method: str, steps: int | None) -> list[int]:
        """The reverse-step schedule: all N steps for DDPM, `steps` evenly spaced for DDIM."""
        if method == "ddpm":
            if steps not in (None, self.n_steps):
                raise DogError(f"DDPM samples all {self.n_steps} steps; use --method ddim for {steps}")
            return list(range(self.n_steps - 1, -1, -1))
        if method != "ddim":
            raise DogError(f"unknown sampling method {method!r}; use 'ddpm' or 'ddim'")
        steps = steps or self.n_steps
        if not 1 <= steps <= self.n_steps:
            raise DogError(f"DDIM steps must be in 1..{self.n_steps}, got {steps}")
        return sorted({int(round(v)) for v in torch.linspace(self.n_steps - 1, 0, steps).tolist()}, reverse=True)

    @torch.no_grad()
    def sample(
        self,
        model: nn.Module,
        cond: torch.Tensor,
        horizon: int,
        method: str = "ddpm",
        steps: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Plans [B, H, D] whose step 0 is `cond` [B, D] (all normalised), unguided."""
        schedule = self.timesteps(method, steps)
        x = torch.randn((cond.shape[0], horizon, cond.shape[1]), generator=generator)
        x[:, 0] = cond
        for k, t in enumerate(schedule):
            x0 = self.x0_hat(model, x, t)
            if self.config.clip_denoised:
                x0 = x0.clamp(-1.0, 1.0)
            x0[:, 0] = cond
            if method == "ddpm":
                x = self.ddpm_step(x, x0, t, generator)
            else:
                x = self.ddim_step(x, x0, t, schedule[k + 1] if k + 1 < len(schedule) else -1)
            x[:, 0] = cond
        return x
