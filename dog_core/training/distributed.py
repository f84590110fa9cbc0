"""Where a training run's processes are: one process on one device, or torchrun's ranks.

`torchrun --nproc_per_node N -m dog_core train ...` starts N processes and sets RANK, WORLD_SIZE
and LOCAL_RANK; `Placement.from_environment` then joins torch.distributed's process group (gloo
on the CPU, NCCL on CUDA, each process on GPU LOCAL_RANK) and the model is wrapped in
DistributedDataParallel. Why the run's result does not depend on N: every rank draws each step's
whole batch from the shared seed (which windows, which diffusion steps, which noise), exactly as
one process would, and computes the loss of its own contiguous share of the rows (`rows`). The
union over ranks is the single-process batch, every sample's noise is the one a single process
draws for that index, and DDP's gradient average over equal shares is the full batch's gradient,
so the runs agree up to the order floats are summed in. Only rank 0 writes checkpoints and logs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import torch
import torch.distributed as dist

from dog_core.devices import resolve_device
from dog_core.errors import DogError


@dataclass(frozen=True)
class Placement:
    """This process's device, its rank and the number of processes training together."""

    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the one process that writes checkpoints and prints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """In a process group (a Placement with world_size > 1 made outside torchrun, as a test
        makes one, computes that rank's rows alone)."""
        return self.world_size > 1 and dist.is_available() and dist.is_initialized()

    def rows(self, batch: int) -> slice:
        """This rank's contiguous share of a batch of `batch` rows."""
        if batch % self.world_size:
            raise DogError(f"a batch of {batch} does not split evenly over {self.world_size} processes")
        share = batch // self.world_size
        return slice(self.rank * share, (self.rank + 1) * share)

    def mean(self, value: torch.Tensor) -> torch.Tensor:
        """The mean of a scalar over the ranks (itself in one process), for logging the batch's loss."""
        if not self.distributed:
            return value.detach()
        out = value.detach().clone()
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
        return out / self.world_size

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    @classmethod
    def from_environment(cls, device: str = "auto") -> Placement:
        """One process on `device`, or, under torchrun (WORLD_SIZE > 1), this rank in a new process group."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls(resolve_device(device))
        local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        chosen = resolve_device(device, local_rank=local_rank)
        if chosen.type == "cuda":
            chosen = torch.device("cuda", local_rank)  # one GPU per process on each node
            torch.cuda.set_device(chosen)
        if chosen.type == "mps":
            raise DogError("--device mps cannot train with torchrun (torch.distributed has no MPS backend)")
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if chosen.type == "cuda" else "gloo")
        return cls(chosen, dist.get_rank(), dist.get_world_size())

    def close(self) -> None:
        """Leave the process group (a no-op for one process)."""
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()
