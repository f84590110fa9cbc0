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
from dog_core.models.kinematics import KinematicConfig, kinematic_residuals

PREDICTIONS = ("x0", "epsilon", "v")
DEFAULT_SAMPLE_STEPS = 100
"""Reverse steps a sampler takes unless told otherwise."""


@dataclass(frozen=True)
class DiffusionConfig:
    """Noise schedule and what the network predicts."""

    n_steps: int = 100
    """Diffusion steps N of the training schedule. Sampling may use fewer (DDPM respaced, or DDIM).
    The shipped model uses 1000: the lowest noise level it learns to remove is then sigma 0.006
    (0.025 at N = 100), and that level sets how exactly plans obey the dynamics."""
    predict: str = "v"
    """What the network predicts: 'x0' (Diffuser's maze2d choice), 'epsilon', or 'v'
    (sqrt(abar) eps - sqrt(1 - abar) x0, Salimans & Ho 2022): x0's accuracy at high noise and
    epsilon's precision at low noise. The shipped model uses 'v': x0-prediction left 0.054 m of
    step-to-step position jitter in plans after 12k steps (the data's own is 0.003 m)."""
    clip_denoised: bool = True
    """Clip x0_hat to the normalised range [-1, 1] while sampling."""
    known_prefix: int = 0
    """Train the network to continue a known past: in each training window the first c + 1 plan
    steps, c drawn from 0..known_prefix, are left clean (as plan step 0 always is) and a mask
    channel marks them, so that sampling with up to that many executed past states inpainted
    (`sample_plans(past=...)`) is what the network learned. 0: plan step 0 alone, no mask channel."""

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

    def __init__(self, config: DiffusionConfig, kinematics: KinematicConfig | None = None) -> None:
        super().__init__()
        self.config = config
        self.kinematics = kinematics
        abar = cosine_alphas_cumprod(config.n_steps)
        buffers = {"abar": abar, "sqrt_abar": abar.sqrt(), "sqrt_1m_abar": (1 - abar).sqrt()}
        for name, value in buffers.items():
            self.register_buffer(name, value.float(), persistent=False)
        self._abar64 = abar

    @property
    def n_steps(self) -> int:
        return self.config.n_steps

    def noise_std(self, t: int) -> float:
        """sigma_t = sqrt(1 - abar_t) as a Python float, from the host copy of the schedule: no
        device round trip per reverse step."""
        return math.sqrt(1.0 - float(self._abar64[t]))

    def extra_inputs(self) -> int:
        """Channels `_net` adds to the network's input: kinematic residuals, the known-step mask."""
        pairs = len(self.kinematics.pairs) if self.kinematics is not None else 0
        return pairs + (1 if self.config.known_prefix else 0)

    def _net(self, model: nn.Module, x_t: torch.Tensor, t: torch.Tensor, known: torch.Tensor | None) -> torch.Tensor:
        """The network's raw output, with the kinematic residual and known-mask channels when
        configured. `known` [B] counts each window's clean leading plan steps (None: 1)."""
        extra = []
        if self.kinematics is not None:
            extra.append(kinematic_residuals(x_t, self.sqrt_1m_abar[t], self.kinematics))
        if self.config.known_prefix:
            counts = torch.ones(x_t.shape[0], device=x_t.device) if known is None else known.to(x_t.device)
            steps = torch.arange(x_t.shape[1], device=x_t.device)
            extra.append((steps[None, :] < counts[:, None]).to(x_t.dtype)[..., None])
        return model(x_t, t, torch.cat(extra, dim=-1)) if extra else model(x_t, t)

    # -- training ----------------------------------------------------------------------------
    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Forward noising: x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise."""
        return self.sqrt_abar[t][:, None, None] * x0 + self.sqrt_1m_abar[t][:, None, None] * noise

    def loss(
        self,
        model: nn.Module,
        x0: torch.Tensor,
        generator: torch.Generator | None = None,
        rows: slice = slice(None),
    ) -> torch.Tensor:
        """Mean squared error of the network's target on the steps not inpainted (1..H-1, or past the
        known prefix `DiffusionConfig.known_prefix` draws), over
        the batch's `rows`: the diffusion steps and noise are drawn for the whole batch `x0` (on the
        CPU generator), so each row's draw depends on the seed and its index alone."""
        b = x0.shape[0]
        t = torch.randint(0, self.n_steps, (b,), generator=generator)[rows].to(x0.device)
        noise = torch.randn(x0.shape, generator=generator)[rows].to(x0.device)
        known = None
        if self.config.known_prefix:  # drawn only then: other models' draws stay as they were
            known = torch.randint(1, self.config.known_prefix + 2, (b,), generator=generator)[rows].to(x0.device)
        x0 = x0[rows]
        x_t = self.q_sample(x0, t, noise)
        counts = known if known is not None else torch.ones(x0.shape[0], device=x0.device)
        clean = torch.arange(x0.shape[1], device=x0.device)[None, :] < counts[:, None]
        x_t = torch.where(clean[..., None], x0, x_t)
        pred = self._net(model, x_t, t, known)
        if self.config.predict == "x0":
            target = x0
        elif self.config.predict == "epsilon":
            target = noise
        else:
            target = self.sqrt_abar[t][:, None, None] * noise - self.sqrt_1m_abar[t][:, None, None] * x0
        if known is None:
            return (pred[:, 1:] - target[:, 1:]).pow(2).mean()
        return (pred - target).pow(2).mean(dim=-1)[~clean].mean()

    # -- sampling ----------------------------------------------------------------------------
    def x0_hat(self, model: nn.Module, x_t: torch.Tensor, t: int, known: int = 1) -> torch.Tensor:
        """The denoised estimate of x_0 from x_t at step t (differentiable through the model), whose
        first `known` plan steps are clean (inpainted)."""
        tt = torch.full((x_t.shape[0],), t, dtype=torch.long, device=x_t.device)
        counts = None if known == 1 else torch.full((x_t.shape[0],), known, device=x_t.device)
        out = self._net(model, x_t, tt, counts)
        if self.config.predict == "x0":
            return out
        if self.config.predict == "v":
            return self.sqrt_abar[t] * x_t - self.sqrt_1m_abar[t] * out
        return (x_t - self.sqrt_1m_abar[t] * out) / self.sqrt_abar[t]

    def ddpm_step(
        self,
        x_t: torch.Tensor,
        x0: torch.Tensor,
        t: int,
        t_prev: int,
        generator: torch.Generator | None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Ancestral step t -> t_prev (t_prev = -1: the clean sample) from q(x_{t_prev} | x_t, x0_hat).

        With t_prev = t - 1 this is DDPM's step; with a sparser schedule it is the same posterior
        over the skipped interval (Nichol & Dhariwal's respacing), so DDPM can run fewer steps.
        `noise` (shaped as x_t), if given, is used instead of a draw from `generator`.
        """
        if t_prev < 0:
            return x0
        abar_t, abar_s = float(self._abar64[t]), float(self._abar64[t_prev])
        alpha = abar_t / abar_s
        coef_x0 = math.sqrt(abar_s) * (1 - alpha) / (1 - abar_t)
        coef_xt = math.sqrt(alpha) * (1 - abar_s) / (1 - abar_t)
        std = math.sqrt((1 - alpha) * (1 - abar_s) / (1 - abar_t))
        if noise is None:
            noise = torch.randn(x_t.shape, generator=generator).to(x_t.device)
        return coef_x0 * x0 + coef_xt * x_t + std * noise

    def ddim_step(self, x_t: torch.Tensor, x0: torch.Tensor, t: int, t_prev: int) -> torch.Tensor:
        """Deterministic DDIM step t -> t_prev (t_prev = -1 means the clean sample)."""
        if t_prev < 0:
            return x0
        eps = (x_t - self.sqrt_abar[t] * x0) / self.sqrt_1m_abar[t]
        return self.sqrt_abar[t_prev] * x0 + self.sqrt_1m_abar[t_prev] * eps

    def timesteps(self, method: str, steps: int | None) -> list[int]:
        """The reverse-step schedule: `steps` evenly spaced from N-1 down to 0.

        `steps=None` takes DEFAULT_SAMPLE_STEPS (or all N if fewer): the full 1000-step chain
        is there (`steps=N`) but costs 10x for no measurable gain in plan quality.
        """
        if method not in ("ddpm", "ddim"):
            raise DogError(f"unknown sampling method {method!r}; use 'ddpm' or 'ddim'")
        steps = min(DEFAULT_SAMPLE_STEPS, self.n_steps) if steps is None else steps
        if not 1 <= steps <= self.n_steps:
            raise DogError(f"{method.upper()} steps must be in 1..{self.n_steps}, got {steps}")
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
        x = torch.randn((cond.shape[0], horizon, cond.shape[1]), generator=generator).to(cond.device)
        x[:, 0] = cond
        for k, t in enumerate(schedule):
            x0 = self.x0_hat(model, x, t)
            if self.config.clip_denoised:
                x0 = x0.clamp(-1.0, 1.0)
            x0[:, 0] = cond
            t_prev = schedule[k + 1] if k + 1 < len(schedule) else -1
            if method == "ddpm":
                x = self.ddpm_step(x, x0, t, t_prev, generator)
            else:
                x = self.ddim_step(x, x0, t, t_prev)
            x[:, 0] = cond
        return x
