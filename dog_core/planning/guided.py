"""Guided sampling (the paper's Eq. reverse_guide): training-free steering of the planner by a goal.

At reverse step n the denoiser gives x0_hat(x_n); the goal's energy g(unnormalise(x0_hat)) is
differentiated with respect to x_n through the network (DPS/FreeDoM style), and
x_{n-1} = step(x_n, x0_hat) - scale * grad; then plan step 0 is inpainted again. Options, all in
`SamplerSettings`: the scale and how it follows the noise level over the reverse steps; how the
gradient is normalised (raw, per-sample unit norm, or per-waypoint clipping); guiding only the
last fraction of the steps; repeated guide iterations per step; DDIM with fewer steps; and a cheap variant whose gradient is taken on x0_hat without
back-propagating through the network. Returns the whole distribution with every term's energy,
and the plan to follow in each (`dog_core.planning.selection`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from dog_core.errors import DogError
from dog_core.goals.batch import GoalBatch
from dog_core.goals.goal import Goal
from dog_core.models.conv_kernels import conv_kernels_for
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.selection import choose, torn, velocity_limits
from dog_core.planning.waypoints import position_velocity_pairs

GRAD_NORMS = ("raw", "unit", "clip")
GUIDE_SCHEDULES = ("flat", "sigma", "sigma2")


@dataclass(frozen=True)
class SamplerSettings:
    """Everything that shapes one guided sample; shared by the CLI, the UI and the benchmarks."""

    samples: int = 64
    """Plans per start state."""
    method: str = "ddpm"
    """'ddpm' (ancestral) or 'ddim' (deterministic)."""
    steps: int | None = None
    """Reverse steps, evenly spaced over the training schedule; None: 100 (or all, if fewer)."""
    scale: float = 1.0
    """Guidance scale eta, in normalised units per unit of energy gradient."""
    grad_norm: str = "unit"
    """'raw'; 'unit': each sample's gradient scaled to unit RMS per state; 'clip': per-waypoint norm <= clip."""
    clip: float = 1.0
    guide_schedule: str = "flat"
    """How the guidance step follows the noise level sigma_t = sqrt(1 - abar_t) over the reverse
    steps: 'flat' (the paper's: scale at every step), 'sigma' (scale * sigma_t / sigma_0) or
    'sigma2' (scale * (sigma_t / sigma_0)^2), sigma_0 the level the run starts from (a warm start
    starts lower). A step that shrinks with the noise lets the last, nearly clean steps restore
    the plan's dynamics: pushed as hard there, a plan tears, metres between two of its steps
    (docs/goals.md, "One sampler for every goal")."""
    guide_fraction: float = 1.0
    """Guide only the last fraction of the reverse steps (1.0: all of them)."""
    guide_iters: int = 1
    """Gradient steps per reverse step."""
    through_model: bool = True
    """False: the cheap variant, gradient of g on x0_hat without back-propagating through the network."""
    warm_fraction: float = 0.5
    """With a warm start (`init` plans): re-noise them to this fraction of the schedule and run
    only the reverse steps from there."""

    def describe(self) -> str:
        """One line for logs: what shaped a distribution."""
        steps = self.steps or "default"
        how = "through the model" if self.through_model else "on x0_hat"
        return (
            f"{self.samples} samples, {self.method} {steps} steps, scale {self.scale:g} ({self.grad_norm}, {how}, "
            f"{self.guide_schedule}), "
            f"guide fraction {self.guide_fraction:g}, iters {self.guide_iters}"
        )

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise DogError(f"samples must be >= 1, got {self.samples}")
        if self.method not in ("ddpm", "ddim"):
            raise DogError(f"method must be 'ddpm' or 'ddim', got {self.method!r}")
        if self.steps is not None and self.steps < 1:
            raise DogError(f"steps must be >= 1 (or left out for the default), got {self.steps}")
        if self.guide_schedule not in GUIDE_SCHEDULES:
            raise DogError(f"guide_schedule must be one of {GUIDE_SCHEDULES}, got {self.guide_schedule!r}")
        if self.grad_norm not in GRAD_NORMS:
            raise DogError(f"grad_norm must be one of {GRAD_NORMS}, got {self.grad_norm!r}")
        if not (0.0 < self.warm_fraction <= 1.0):
            raise DogError(f"warm_fraction must be in (0, 1], got {self.warm_fraction}")
        if not (0.0 <= self.guide_fraction <= 1.0):
            raise DogError(f"guide_fraction must be in [0, 1], got {self.guide_fraction}")
        for name, ok, rule in (
            ("scale", 0 <= self.scale < math.inf, "a finite number >= 0"),
            ("clip", 0 < self.clip < math.inf, "a finite number > 0"),
            ("guide_iters", self.guide_iters >= 1, ">= 1"),
        ):
            if not ok:
                raise DogError(f"{name} must be {rule}, got {getattr(self, name)}")


@dataclass
class Plan:
    """A sampled distribution: plans [E, N, H, D] (physical), energies, the chosen plan per start."""

    plans: np.ndarray
    energy: np.ndarray  # [E, N] weighted total (inf where invalid)
    terms: dict[str, np.ndarray]  # name -> [E, N] unweighted
    valid: np.ndarray  # [E, N] False where the goal gave a non-finite energy or gradient
    chosen: np.ndarray  # [E] index of the lowest-energy followable plan (`dog_core.planning.selection`)
    seconds: float
    dims: tuple[str, ...] = field(default=())
    followable: np.ndarray | None = None
    """[E, N] False where a plan is torn or crosses a region its goal excludes."""
    goal_version: int = -1
    """Which of an `Agent`'s goals it was made for (`Agent.goal_version`); -1 outside an agent."""

    def best(self) -> np.ndarray:
        """The chosen plan of each start, [E, H, D]."""
        return self.plans[np.arange(len(self.chosen)), self.chosen]


def _step_factor(settings: SamplerSettings, noise_std: float, first_std: float) -> float:
    """How much of the guidance scale a reverse step takes at noise level `noise_std`
    (sqrt(1 - abar_t)), for a run whose first reverse step is at `first_std`."""
    if settings.guide_schedule == "flat":
        return 1.0
    r = noise_std / first_std
    return r if settings.guide_schedule == "sigma" else r * r


def _normalise_grad(grad: torch.Tensor, settings: SamplerSettings) -> torch.Tensor:
    if settings.grad_norm == "raw":
        return grad
    if settings.grad_norm == "unit":
        rms = grad.pow(2).mean(dim=(1, 2), keepdim=True).sqrt()
        return grad / rms.clamp(min=1e-12) * (rms > 0)
    norms = grad.norm(dim=-1, keepdim=True)
    return grad * (settings.clip / norms.clamp(min=settings.clip))


@dataclass
class PlanRequest:
    """One caller's share of a batched sampler call (`sample_batch`): its goal, start states
    [E, D] (or [D]), noise seed, and its history, warm-start plans and past if any (as `sample_plans`)."""

    goal: Goal | GoalBatch
    starts: np.ndarray
    seed: int | None = 0
    history: torch.Tensor | None = None
    init: np.ndarray | None = None
    past: np.ndarray | None = None

    def batch_key(self) -> tuple[bool, bool, int]:
        """Requests with the same key (and settings) can share a network call: warm or cold run
        different reverse steps, and histories or pasts of other lengths do not stack."""
        return self.init is not None, self.history is not None, 0 if self.past is None else self.past.shape[-2]


def _start_states(planner: DiffusionPlanner, starts) -> np.ndarray:
    s = np.atleast_2d(np.asarray(starts, dtype=np.float32))
    if s.shape[1] == 2 and planner.state_dim == 4:
        s = np.concatenate([s, np.zeros((len(s), 2), np.float32)], axis=1)
    if s.ndim != 2 or s.shape[1] != planner.state_dim or not np.isfinite(s).all():
        raise DogError(f"start states must be {planner.state_dim} finite numbers each, got shape {s.shape}")
    return s


def _goal_names(goal: Goal | GoalBatch) -> set[str]:
    return {n for g in (goal.goals if isinstance(goal, GoalBatch) else [goal]) for n in g.names}


class _Noise:
    """Each request's noise from its own seed, in blocks of its rows: a request gets the numbers
    it would get sampled alone, whichever others share the call. Drawn on the CPU, so that a seed
    gives one plan on any device."""

    def __init__(self, seeds: list[int | None], rows: list[int], device: torch.device) -> None:
        self.gens = [torch.Generator().manual_seed(s) if s is not None else None for s in seeds]
        self.rows, self.device = rows, device

    def draw(self, per_row: tuple[int, ...]) -> torch.Tensor:
        blocks = [torch.randn((r, *per_row), generator=g) for g, r in zip(self.gens, self.rows)]
        return (blocks[0] if len(blocks) == 1 else torch.cat(blocks)).to(self.device)


def sample_plans(
    planner: DiffusionPlanner,
    goal: Goal | GoalBatch,
    starts: np.ndarray,
    settings: SamplerSettings,
    seed: int | None = 0,
    history: torch.Tensor | None = None,
    init: np.ndarray | None = None,
    trace: list[np.ndarray] | None = None,
    past: np.ndarray | None = None,
) -> Plan:
    """Guided plans from each start state in `starts` [E, D] (or [D]), `settings.samples` each.

    `history` is the executed path so far, [T, D] shared or [E, T, D] per start, for goals
    that need it (path length). `init` [E, N, H, D] (physical; e.g. the last plans shifted by the
    time that passed) warm-starts sampling: they are noised to `settings.warm_fraction` of the
    schedule and only the reverse steps below that run. `trace`, if a list, gets x_t after each
    reverse step (physical, [E, N, H, D], from the starting noise to the returned plans), so that a
    viewer can show the denoising; None (the default) records nothing.

    `past` [E, C, D] (physical, oldest first) are executed states C, ..., 1 plan steps before each
    start: they are inpainted before the start as the start itself is, so that a plan continues
    the motion it is in (a state without velocities says where a body is, not where it is going).
    The plans returned, and `init`, then hold H - C states, from the start on.
    """
    (out,) = sample_batch(planner, [PlanRequest(goal, starts, seed, history, init, past)], settings, trace)
    if isinstance(out, DogError):
        raise out
    return out


def sample_batch(
    planner: DiffusionPlanner,
    requests: list[PlanRequest],
    settings: SamplerSettings,
    trace: list[np.ndarray] | None = None,
) -> list[Plan | DogError]:
    """`sample_plans` for several callers in one network call per reverse step: each request's
    plans, or the DogError that is its alone (its goal not finite for any of its plans). Requests
    must share `batch_key()`; a request gets the plans it would get alone, up to float round-off
    of the larger batch."""
    t0 = time.perf_counter()
    if not requests or len({r.batch_key() for r in requests}) != 1:
        raise DogError("a batched sampler call needs requests that are all warm or all cold, with or without history")
    starts = [_start_states(planner, r.starts) for r in requests]
    sizes = [len(x) for x in starts]
    s = np.concatenate(starts)
    n_starts, n = len(s), settings.samples
    past = _pasts(planner, requests, sizes)
    c = past.shape[1]  # the plan's index of the start
    h = planner.horizon - c  # the states returned, the start on
    if len(requests) == 1:
        goal, history, init = requests[0].goal, requests[0].history, requests[0].init
    else:
        per_start = [
            g
            for r, e in zip(requests, sizes)
            for g in (r.goal.goals if isinstance(r.goal, GoalBatch) else [r.goal] * e)
        ]
        goal = GoalBatch(per_start)
        history = _stacked_history(requests, sizes)
        init = None if requests[0].init is None else np.concatenate([np.asarray(r.init, np.float32) for r in requests])
    diffusion, model, norm = planner.diffusion, planner.model, planner.normalizer
    device = planner.device
    noise = _Noise([r.seed for r in requests], [e * n for e in sizes], device)
    known = torch.from_numpy(np.concatenate([past, s[:, None]], axis=1)).to(device)  # [E, C + 1, D]
    cond = norm.normalize(known).repeat_interleave(n, dim=0)
    schedule = diffusion.timesteps(settings.method, settings.steps)
    if init is not None:
        t_warm = settings.warm_fraction * (diffusion.n_steps - 1)
        schedule = [t for t in schedule if t <= t_warm] or [0]
    first_std = diffusion.noise_std(schedule[0])
    n_guided = int(round(settings.guide_fraction * len(schedule)))
    guided_from = len(schedule) - n_guided
    guide = settings.scale > 0 and goal.terms and n_guided > 0
    bad = torch.zeros(len(cond), dtype=torch.bool, device=device)
    if history is not None:
        history = history.to(device)
    if history is not None and history.dim() == 3:  # one history per start: repeat it per sample
        if len(history) != n_starts:
            raise DogError(f"history holds {len(history)} episodes for {n_starts} start states")
        history = history.repeat_interleave(n, dim=0)

    def denoise(x_n: torch.Tensor, t: int, guided: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
        """x0_hat(x_n) with step 0 inpainted, and (if guided) the normalised energy gradient."""
        nonlocal bad
        with torch.enable_grad():
            x_in = x_n.detach().requires_grad_(guided and settings.through_model)
            x0 = diffusion.x0_hat(model, x_in, t, known=c + 1)
            if diffusion.config.clip_denoised:
                x0 = x0.clamp(-1.0, 1.0)
            x0 = torch.cat([cond, x0[:, c + 1 :]], dim=1)
            if not guided:
                return x0.detach(), None
            if not settings.through_model:
                x0 = x0.detach().requires_grad_(True)
            energy = goal.energy(norm.unnormalize(x0[:, c:]), history)
            finite = torch.isfinite(energy)
            (grad,) = torch.autograd.grad(
                torch.where(finite, energy, 0.0).sum(), x_in if settings.through_model else x0
            )
        finite &= torch.isfinite(grad).all(dim=(1, 2))
        bad |= ~finite
        grad = _normalise_grad(torch.where(finite[:, None, None], grad, 0.0), settings)
        grad[:, : c + 1] = 0.0
        return x0.detach(), grad

    x = noise.draw((planner.horizon, planner.state_dim))
    if init is not None:
        init = np.asarray(init, dtype=np.float32)
        if init.shape != (n_starts, n, h, planner.state_dim) or not np.isfinite(init).all():
            raise DogError(
                f"warm-start plans must be finite, shaped {(n_starts, n, h, planner.state_dim)}; got {init.shape}"
            )
        full = np.concatenate([np.repeat(past[:, None], n, axis=1), init], axis=2)
        x0_init = norm.normalize(torch.from_numpy(full.reshape(-1, planner.horizon, planner.state_dim)).to(device))
        t = schedule[0]
        x = diffusion.sqrt_abar[t] * x0_init.clamp(-1.0, 1.0) + diffusion.sqrt_1m_abar[t] * x
    x[:, : c + 1] = cond

    def physical(x: torch.Tensor) -> torch.Tensor:
        """The plans from the start on, in physical units, the start exactly as given."""
        phys = norm.unnormalize(x[:, c:].clamp(-1.0, 1.0) if diffusion.config.clip_denoised else x[:, c:])
        phys[:, 0] = known[:, c].repeat_interleave(n, dim=0)
        return phys

    if trace is not None:
        trace.append(physical(x).reshape(n_starts, n, h, planner.state_dim).cpu().numpy())
    with conv_kernels_for(model, len(cond), device):  # the playground's 8 plans: ATen's kernels
        for k, t in enumerate(schedule):
            guided = bool(guide) and k >= guided_from
            step = settings.scale * _step_factor(settings, diffusion.noise_std(t), first_std)
            # Repeated iterations: the first guide_iters - 1 gradient steps refine x_n in place,
            # the last goes with the reverse step.
            for _ in range(settings.guide_iters - 1 if guided else 0):
                _, grad = denoise(x, t, True)
                x = x - step * grad
                x[:, : c + 1] = cond
            x0, grad = denoise(x, t, guided)
            t_prev = schedule[k + 1] if k + 1 < len(schedule) else -1
            if settings.method == "ddpm":
                fresh = noise.draw(tuple(x.shape[1:])) if t_prev >= 0 else None
                x = diffusion.ddpm_step(x, x0, t, t_prev, None, noise=fresh)
            else:
                x = diffusion.ddim_step(x, x0, t, t_prev)
            if grad is not None:
                x = x - step * grad
            x[:, : c + 1] = cond
            if trace is not None:
                trace.append(physical(x).reshape(n_starts, n, h, planner.state_dim).cpu().numpy())

    phys = physical(x)
    with torch.no_grad():
        terms = goal.term_energies(phys, history) if goal.terms else {}
        total = goal.energy(phys, history)
        pairs, step_seconds = position_velocity_pairs(planner)
        unfollowable = torn(phys, pairs, step_seconds, velocity_limits(norm, pairs))
        if goal.terms:
            unfollowable |= goal.excludes(phys)
    bad |= ~torch.isfinite(total)
    total = torch.where(bad, torch.inf, total)
    shape = (n_starts, n)
    energy = total.reshape(shape).cpu().numpy()  # the hand-over to the host: once per call
    valid = ~bad.reshape(shape).cpu().numpy()
    followable = ~unfollowable.reshape(shape).cpu().numpy()
    plans = phys.reshape(n_starts, n, h, planner.state_dim).cpu().numpy()
    terms = {k: v.reshape(shape).cpu().numpy() for k, v in terms.items()}
    seconds = time.perf_counter() - t0
    out: list[Plan | DogError] = []
    for r, (a, b) in zip(requests, _spans(sizes)):
        if not valid[a:b].any():
            out.append(DogError("the goal's energy or gradient is not finite for any plan (NaN/inf everywhere)"))
            continue
        names = _goal_names(r.goal) if len(requests) > 1 else set(terms)
        out.append(
            Plan(
                plans=plans[a:b],
                energy=energy[a:b],
                terms={k: v[a:b] for k, v in terms.items() if k in names},
                valid=valid[a:b],
                chosen=choose(energy[a:b], valid[a:b], followable[a:b]),
                followable=followable[a:b],
                seconds=seconds,
                dims=planner.state_dims,
            )
        )
    return out


def _spans(sizes: list[int]) -> list[tuple[int, int]]:
    ends = np.cumsum(sizes)
    return [(int(e - k), int(e)) for e, k in zip(ends, sizes)]


def _pasts(planner: DiffusionPlanner, requests: list[PlanRequest], sizes: list[int]) -> np.ndarray:
    """The requests' pasts as one array [E, C, D] (C = 0 without); checked finite and in shape."""
    if requests[0].past is None:
        return np.zeros((sum(sizes), 0, planner.state_dim), np.float32)
    out = []
    for r, e in zip(requests, sizes):
        p = np.asarray(r.past, dtype=np.float32)
        p = p[None] if p.ndim == 2 else p
        c = p.shape[1] if p.ndim == 3 else -1
        if p.shape != (e, c, planner.state_dim) or not 0 < c < planner.horizon - 1 or not np.isfinite(p).all():
            raise DogError(
                f"past states must be finite, shaped (starts, C, {planner.state_dim}) with 0 < C < "
                f"{planner.horizon - 1}; got {p.shape}"
            )
        out.append(p)
    return np.concatenate(out)


def _stacked_history(requests: list[PlanRequest], sizes: list[int]) -> torch.Tensor | None:
    """The requests' histories as one per start [E, T, D] (they must be equally long)."""
    if requests[0].history is None:
        return None
    per_start = []
    for r, e in zip(requests, sizes):
        h = r.history if r.history.dim() == 3 else r.history[None].expand(e, -1, -1)
        per_start.append(h)
    if len({h.shape[1:] for h in per_start}) != 1:
        raise DogError("batched requests' histories must be equally long")
    return torch.cat(per_start)
