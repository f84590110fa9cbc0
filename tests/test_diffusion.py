"""The diffusion maths: schedule, Tweedie's x0_hat, DDPM/DDIM reverse steps, inpainting of step 0."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from dog_core.errors import DogError
from dog_core.models.diffusion import DiffusionConfig, GaussianDiffusion, cosine_alphas_cumprod
from dog_core.models.unet import TemporalUnet, UnetConfig


class Oracle(nn.Module):
    """A 'network' that knows the clean sample (x0-prediction) or the true noise (epsilon)."""

    def __init__(self, diffusion: GaussianDiffusion, x0: torch.Tensor) -> None:
        super().__init__()
        self.diffusion, self.x0 = diffusion, x0

    def forward(self, x_t, t):
        d = self.diffusion
        if d.config.predict == "x0":
            return self.x0.expand_as(x_t)
        a, b = d.sqrt_abar[t][:, None, None], d.sqrt_1m_abar[t][:, None, None]
        eps = (x_t - a * self.x0) / b
        return eps if d.config.predict == "epsilon" else a * eps - b * self.x0


def test_cosine_schedule_is_monotone_and_ends_near_pure_noise():
    abar = cosine_alphas_cumprod(100)
    assert abar.shape == (100,) and (abar[1:] < abar[:-1]).all()
    assert 0.99 < abar[0] < 1.0 and abar[-1] < 1e-3


@pytest.mark.parametrize("predict", ["x0", "epsilon", "v"])
def test_x0_hat_is_tweedies_estimate(predict):
    d = GaussianDiffusion(DiffusionConfig(n_steps=50, predict=predict))
    x0 = torch.rand(3, 8, 4) * 2 - 1
    noise = torch.randn(3, 8, 4)
    for t in (0, 10, 49):
        x_t = d.q_sample(x0, torch.full((3,), t), noise)
        torch.testing.assert_close(d.x0_hat(Oracle(d, x0), x_t, t), x0, atol=2e-3, rtol=0)


@pytest.mark.parametrize("predict", ["x0", "v"])
@pytest.mark.parametrize("method, steps", [("ddpm", None), ("ddim", 50), ("ddim", 7)])
def test_reverse_process_with_an_oracle_recovers_the_sample(method, steps, predict):
    d = GaussianDiffusion(DiffusionConfig(n_steps=50, predict=predict, clip_denoised=False))
    x0 = torch.rand(1, 8, 4) * 2 - 1
    cond = x0[:, 0]
    out = d.sample(
        Oracle(d, x0), cond, horizon=8, method=method, steps=steps, generator=torch.Generator().manual_seed(0)
    )
    torch.testing.assert_close(out, x0, atol=1e-4, rtol=0)


def test_step_zero_is_inpainted_and_samples_are_seeded():
    d = GaussianDiffusion(DiffusionConfig(n_steps=10))
    model = TemporalUnet(UnetConfig(dim=8, dim_mults=(1, 2), groups=4))
    cond = torch.tensor([[0.1, -0.2, 0.3, 0.0]]).expand(5, -1)
    a = d.sample(model, cond, 16, generator=torch.Generator().manual_seed(3))
    b = d.sample(model, cond, 16, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a, b) and torch.equal(a[:, 0], cond)
    c = d.sample(model, cond, 16, generator=torch.Generator().manual_seed(4))
    assert not torch.equal(a, c)


def test_ddim_schedule_and_bad_settings():
    d = GaussianDiffusion(DiffusionConfig(n_steps=100))
    assert d.timesteps("ddpm", None) == list(range(99, -1, -1))
    s = d.timesteps("ddim", 10)
    assert len(s) == 10 and s[0] == 99 and s[-1] == 0
    with pytest.raises(DogError, match="DDIM steps"):
        d.timesteps("ddim", 500)
    big = GaussianDiffusion(DiffusionConfig(n_steps=1000))
    assert len(big.timesteps("ddpm", None)) == 100 and len(big.timesteps("ddpm", 1000)) == 1000
    with pytest.raises(DogError, match="unknown sampling method"):
        d.timesteps("euler", None)
    with pytest.raises(DogError, match="predict"):
        DiffusionConfig(predict="score")


def test_unet_shapes_and_config_checks():
    model = TemporalUnet(UnetConfig(dim=16, dim_mults=(1, 2, 4)))
    x = torch.randn(2, 64, 4)
    assert model(x, torch.tensor([0, 99])).shape == (2, 64, 4)
    n_down_blocks = sum(1 for level in model.downs for m in level if m.__class__.__name__ == "ResidualTemporalBlock")
    assert n_down_blocks == 6  # the paper's appendix: 6 residual blocks on the way down
    with pytest.raises(DogError, match="groups"):
        UnetConfig(dim=12, groups=8)


@pytest.mark.parametrize(("t", "t_prev"), [(10, 9), (500, 400), (999, 0)])
def test_respaced_ddpm_step_keeps_the_forward_marginal(t, t_prev):
    """Given the true x0, one ancestral step t -> t_prev from x_t ~ q(x_t | x0) must land on
    q(x_t_prev | x0) = N(sqrt(abar_s) x0, 1 - abar_s): wrong posterior coefficients would not."""
    d = GaussianDiffusion(DiffusionConfig(n_steps=1000))
    gen = torch.Generator().manual_seed(0)
    x0 = torch.full((20000, 1, 1), 0.7)
    x_t = d.q_sample(x0, torch.full((20000,), t), torch.randn(x0.shape, generator=gen))
    x_s = d.ddpm_step(x_t, x0, t, t_prev, gen)
    assert abs(x_s.mean().item() - d.sqrt_abar[t_prev].item() * 0.7) < 0.02
    assert abs(x_s.var().item() - (1 - d.abar[t_prev].item())) < 0.03 * (1 - d.abar[t_prev].item()) + 1e-4


def test_inference_mish_is_the_same_function():
    """The U-Net's no-grad Mish (one exp) must equal torch's, or fast sampling would change plans."""
    from torch.nn import functional as F

    from dog_core.models.unet import Mish

    m = Mish().eval()
    x = torch.linspace(-40, 40, 20001)
    with torch.no_grad():
        torch.testing.assert_close(m(x), F.mish(x), atol=5e-6, rtol=1e-5)
    model = TemporalUnet(UnetConfig(dim=8, dim_mults=(1, 2), groups=4)).eval()
    xt, t = torch.randn(3, 16, 4), torch.tensor([0, 5, 9])
    with torch.no_grad():
        fast = model(xt, t)
    with torch.enable_grad():
        exact = model(xt.requires_grad_(True), t)
    torch.testing.assert_close(fast, exact.detach(), atol=1e-5, rtol=1e-5)


def _continue(diffusion, model, known: torch.Tensor, horizon: int) -> torch.Tensor:
    """DDIM 10 plans [B, horizon, D] whose first len(known) steps are inpainted from `known` [B, K, D]."""
    k = known.shape[1]
    g = torch.Generator().manual_seed(1)
    x = torch.randn((known.shape[0], horizon, known.shape[2]), generator=g)
    schedule = diffusion.timesteps("ddim", 10)
    for i, t in enumerate(schedule):
        x[:, :k] = known
        with torch.no_grad():
            x0 = diffusion.x0_hat(model, x, t, known=k).clamp(-1, 1)
        x0[:, :k] = known
        x = diffusion.ddim_step(x, x0, t, schedule[i + 1] if i + 1 < len(schedule) else -1)
    x[:, :k] = known
    return x


def test_a_known_prefix_teaches_the_network_to_continue_the_motion():
    """Sequences that move up or down at one speed from a random place: from the current step
    alone the direction is a coin flip; trained with known prefixes (and a mask channel), the
    network continues the motion its inpainted past shows."""
    torch.manual_seed(0)
    diffusion = GaussianDiffusion(DiffusionConfig(n_steps=50, predict="v", known_prefix=3))
    assert diffusion.extra_inputs() == 1
    model = TemporalUnet(UnetConfig(state_dim=1, dim=16, dim_mults=(1, 2), groups=4, extra_inputs=1))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    steps = torch.arange(8, dtype=torch.float32)[None, :, None]

    def windows(n: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        v = torch.randint(0, 2, (n,), generator=g).float() * 2 - 1
        start = torch.rand((n,), generator=g) * 0.6 - 0.3
        return start[:, None, None] + 0.08 * v[:, None, None] * steps, v

    g = torch.Generator().manual_seed(0)
    for _ in range(400):
        x0, _ = windows(64, g)
        loss = diffusion.loss(model, x0, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    x0, v = windows(64, torch.Generator().manual_seed(5))
    went = _continue(diffusion, model, x0[:, :3], 8)[:, -1, 0] - x0[:, 2, 0]
    alone = _continue(diffusion, model, x0[:, 2:3], 6)[:, -1, 0] - x0[:, 2, 0]
    assert (torch.sign(went) == v).float().mean() >= 0.9
    assert (torch.sign(alone) == v).float().mean() <= 0.75  # the past is what told it
