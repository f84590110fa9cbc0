"""Which CPU kernels the planner's convolutions run on, by the size of the batch.

oneDNN (mkldnn), torch's default on the CPU, costs a fixed few tenths of a millisecond per
convolution; at the playground's batch (8 plans on a two-level U-Net) that dominates, and ATen's
own kernels run a guided reverse step ~1.6x faster, while from 16 plans up, or on wider networks,
oneDNN is 1.5-4x faster (docs/benchmarks.md, "Convolution kernels for small batches").
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

from dog_core.models.unet import TemporalUnet

SMALL_WORK = 256
"""Rows times the U-Net's widest channel count at or below which ATen's kernels are used."""


@contextmanager
def conv_kernels_for(model: TemporalUnet, rows: int, device: torch.device) -> Iterator[None]:
    """Run the block's convolutions (forward and backward) on ATen's kernels when the batch is
    small for `model`, else leave torch's choice. The switch is process-wide while the block runs;
    another thread's convolutions meanwhile compute the same values on the other kernels."""
    if device.type != "cpu" or rows * model.config.widest > SMALL_WORK or not torch.backends.mkldnn.enabled:
        yield
        return
    torch.backends.mkldnn.enabled = False
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = True
