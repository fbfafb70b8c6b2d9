"""The one place that reads and writes skrl's private distributed state (skrl 2.1's `skrl.config.torch`).

skrl learns data-parallel once `skrl.config.torch` says the run is distributed, but it reads that once, from the
environment, when it is imported, and offers no setter; its agents read only the properties. `tell_skrl` sets
the fields behind them after `distributed.init_distributed` created the process group. Teachers loaded to label
(never to learn) are built with the flag lowered, and a teacher's RunningStandardScalers pool their statistics
over the ranks (through the scaler's own parallel-variance update). Nothing here imports skrl at import time:
skrl must be imported with the run hidden (see `distributed.py`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import torch
import torch.distributed as dist

_FIELDS = ("_rank", "_local_rank", "_world_size", "_is_distributed")


def tell_skrl(rank: int, local_rank: int, world_size: int, device: str) -> None:
    """Import skrl with WORLD_SIZE hidden (or it calls init_process_group("nccl") again) and tell it the run."""
    saved = os.environ["WORLD_SIZE"]
    if "skrl" not in sys.modules:
        os.environ["WORLD_SIZE"] = "1"
    try:
        import skrl
    finally:
        os.environ["WORLD_SIZE"] = saved

    torch_config = skrl.config.torch
    if not all(hasattr(torch_config, name) for name in _FIELDS):
        raise RuntimeError(f"skrl {skrl.__version__}: skrl.config.torch has no _rank/_world_size; "
                           "bidexhd's distributed set-up supports skrl 2.1")
    torch_config._rank, torch_config._local_rank, torch_config._world_size = rank, local_rank, world_size
    torch_config._is_distributed = True
    torch_config.device = device


@contextmanager
def skrl_not_distributed() -> Iterator[None]:
    """skrl told, for the block, that the run is not distributed (`DistributedContext.frozen_skrl_agents`)."""
    import skrl

    skrl.config.torch._is_distributed = False
    try:
        yield
    finally:
        skrl.config.torch._is_distributed = True


def pool_scalers(modules: Mapping[str, Mapping[str, Any]], collective_device: torch.device) -> None:
    """Every skrl RunningStandardScaler among `modules` updated, in training calls, from the union of the ranks'
    batches (one all-reduce of their moment sums on `collective_device`) instead of the local batch
    (`DistributedContext.pool_scaler_statistics`)."""
    from skrl.resources.preprocessors.torch import RunningStandardScaler

    def update_from_all_ranks(scaler, args: tuple, kwargs: dict) -> tuple[tuple, dict] | None:
        x = args[0] if args else kwargs.get("x")
        if not kwargs.get("train") or x is None:
            return None
        with torch.no_grad():
            sums = moment_sums(x.reshape(-1, x.shape[-1]) if x.dim() == 3 else x).to(collective_device)
            dist.all_reduce(sums)
            mean, var, count = moments_from_sums(sums.to(scaler.running_mean.device))
            scaler._parallel_variance(mean, var, count)
        return args, {**kwargs, "train": False}  # already updated: skrl must not add the local batch again

    for named in modules.values():
        for module in named.values():
            if isinstance(module, RunningStandardScaler):
                module.register_forward_pre_hook(update_from_all_ranks, with_kwargs=True)


def moment_sums(batch: torch.Tensor) -> torch.Tensor:
    """[n, Σx, Σx²] of a (n, features) batch in float64, flattened: summing these over batches and handing the
    total to `moments_from_sums` gives the mean and variance of the batches put together."""
    x = batch.double()
    return torch.cat([torch.tensor([x.shape[0]], dtype=torch.float64, device=x.device), x.sum(0), (x * x).sum(0)])


def moments_from_sums(sums: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Mean, unbiased variance (as torch.var, which skrl's scaler uses) and count from summed `moment_sums`."""
    count, rest = sums[0], sums[1:]
    total, squares = rest.chunk(2)
    mean = total / count
    var = (squares - count * mean * mean).clamp(min=0.0) / (count - 1).clamp(min=1.0)
    return mean, var, int(count.item())
