"""One training loop for both networks: Adam, EMA weights, seeded, resumable, with a progress bar.

Every `save_every` steps it writes the resumable state (`NAME.train.safetensors/.json`: weights,
EMA, Adam moments, RNG states, step) and the deployable EMA checkpoint (`NAME.safetensors/.json`).
Run it again with the same out dir and it resumes where the last save left off; the batches it
then draws are the ones an uninterrupted run would have drawn. Under torchrun each rank computes
its share of every batch (`dog_core.training.distributed`); the result and the files are those of
one process, so a run can resume with another number of processes or on another device.
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from dog_core.errors import DogError
from dog_core.models.checkpoint import code_version, load_checkpoint, save_checkpoint
from dog_core.training.distributed import Placement


@dataclass(frozen=True)
class LoopConfig:
    """Optimisation settings shared by the planner and the executor."""

    steps: int = 10_000
    batch_size: int = 128
    lr: float = 2e-4
    lr_final: float | None = None
    """If set, the learning rate follows a cosine from `lr` down to `lr_final` over `steps`:
    the late, small steps are what make a denoiser precise at the lowest noise levels."""
    ema_decay: float = 0.995
    ema_start: int = 500
    """Steps before the EMA starts tracking (it copies the weights until then)."""
    save_every: int = 1000
    seed: int = 0
    threads: int = 0
    """torch threads; 0 keeps torch's default."""

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "save_every"):
            if getattr(self, name) < 1:
                raise DogError(f"training {name} must be >= 1, got {getattr(self, name)}")
        if not (0.0 <= self.ema_decay < 1.0) or not (self.lr > 0 and math.isfinite(self.lr)):
            raise DogError(f"need 0 <= ema_decay < 1 and lr > 0: {self}")
        if self.lr_final is not None and not (0 < self.lr_final <= self.lr):
            raise DogError(f"need 0 < lr_final <= lr: {self}")


def _cosine_lr(config: LoopConfig, step: int) -> float:
    """The learning rate for optimiser step `step` (0-based) of a cosine decay to lr_final."""
    frac = step / max(config.steps - 1, 1)
    return config.lr_final + 0.5 * (config.lr - config.lr_final) * (1 + math.cos(math.pi * frac))


@dataclass
class LoopResult:
    steps: int
    losses: list[float]
    seconds: float
    resumed_from: int


def _flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    tensors, scalars = {}, {}
    for pid, state in opt.state_dict()["state"].items():
        for key, value in state.items():
            if torch.is_tensor(value):
                tensors[f"opt.{pid}.{key}"] = value
            else:
                scalars[f"{pid}.{key}"] = value
    return tensors, scalars


def _restore_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], scalars: dict[str, Any]) -> None:
    sd = opt.state_dict()
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        if name.startswith("opt."):
            _, pid, key = name.split(".", 2)
            state.setdefault(int(pid), {})[key] = value
    for name, value in scalars.items():
        pid, key = name.split(".", 1)
        state.setdefault(int(pid), {})[key] = value
    sd["state"] = state
    opt.load_state_dict(sd)


LossFn = Callable[[nn.Module, np.random.Generator, torch.Generator, slice], torch.Tensor]
"""`loss_fn(net, np_rng, torch_gen, rows)`: draws the step's whole batch from the generators (on
the CPU, so that a seed gives the same batch on every device) and returns the mean loss of its
`rows`, this process's share."""


def train_loop(
    model: nn.Module,
    loss_fn: LossFn,
    config: LoopConfig,
    out_dir: str | Path,
    name: str,
    meta: dict[str, Any],
    progress: bool = True,
    placement: Placement | None = None,
) -> LoopResult:
    """Train `model` on `loss_fn` and save it as `out_dir/name` (rank 0 only).

    `meta` (architecture, normaliser, data) goes into the deployable checkpoint's JSON. The model
    runs on `placement.device`; under torchrun it is wrapped in DistributedDataParallel.
    """
    placement = placement or Placement()
    out_dir = Path(out_dir)
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    model.to(placement.device)
    rows = placement.rows(config.batch_size)
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    rng = np.random.default_rng(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    step, losses = 0, []
    state_name = f"{name}.train"
    if (out_dir / f"{state_name}.json").exists():
        tensors, saved = load_checkpoint(out_dir, state_name)
        same_model = json.loads(json.dumps(meta)) == saved.get("meta")
        if saved.get("loop") != asdict(config) | {"steps": saved["loop"]["steps"]} or not same_model:
            raise DogError(
                f"{out_dir / (state_name + '.json')} was saved with other training settings or another "
                "model/dataset; "
                "use another --out or delete it"
            )
        model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
        ema.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
        _restore_optimizer(opt, tensors, saved["optimizer_scalars"])
        rng.bit_generator.state = saved["numpy_rng"]
        gen.set_state(tensors["torch_gen_state"])
        step, losses = int(saved["step"]), list(saved["losses"])
    resumed_from = step
    if step >= config.steps:
        return LoopResult(steps=step, losses=losses, seconds=0.0, resumed_from=resumed_from)

    def save() -> None:
        if not placement.is_main:
            return
        opt_tensors, opt_scalars = _flatten_optimizer(opt)
        tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
        tensors |= {f"ema.{k}": v for k, v in ema.state_dict().items()}
        tensors |= opt_tensors | {"torch_gen_state": gen.get_state()}
        state_meta = {
            "loop": asdict(config),
            "meta": meta,
            "step": step,
            "losses": losses,
            "numpy_rng": rng.bit_generator.state,
            "optimizer_scalars": opt_scalars,
        }
        save_checkpoint(out_dir, state_name, tensors, json.loads(json.dumps(state_meta)))
        save_checkpoint(
            out_dir,
            name,
            ema.state_dict(),
            {
                **meta,
                "train_steps": step,
                "loop": asdict(config),
                "code_version": code_version(),
                "final_loss": float(np.mean(losses[-100:])) if losses else None,
            },
        )

    net = model
    if placement.distributed:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[placement.device] if placement.device.type == "cuda" else None)
    t0 = time.perf_counter()
    shown = progress and placement.is_main
    bar = tqdm(total=config.steps, initial=step, desc=f"train {name}", unit="step", disable=not shown)
    model.train()
    try:
        while step < config.steps:
            loss = loss_fn(net, rng, gen, rows)
            batch_loss = placement.mean(loss)
            if not torch.isfinite(batch_loss):
                raise DogError(f"training {name} diverged at step {step} (loss {batch_loss.item()})")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.lr_final is not None:
                for group in opt.param_groups:
                    group["lr"] = _cosine_lr(config, step)
            opt.step()
            step += 1
            with torch.no_grad():
                decay = config.ema_decay if step > config.ema_start else 0.0
                for pe, pm in zip(ema.parameters(), model.parameters()):
                    pe.mul_(decay).add_(pm.detach(), alpha=1 - decay)
                for be, bm in zip(ema.buffers(), model.buffers()):
                    be.copy_(bm)
            losses.append(float(batch_loss.item()))
            elapsed = time.perf_counter() - t0
            bar.update(1)
            if step % 20 == 0 or step == config.steps:
                bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}", sps=f"{(step - resumed_from) / elapsed:.1f}")
            if step % config.save_every == 0 or step == config.steps:
                save()
    finally:
        bar.close()
    placement.barrier()  # the others wait for rank 0's files, so that what follows can read them
    return LoopResult(steps=step, losses=losses, seconds=time.perf_counter() - t0, resumed_from=resumed_from)
