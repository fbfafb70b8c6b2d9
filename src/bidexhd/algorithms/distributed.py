"""Data-parallel training over torch distributed (`torchrun`): one process per GPU (or CPU slot), each with its
own envs, one shared set of weights.

skrl does the learning side once `skrl.config.torch` says the run is distributed: it broadcasts rank 0's
initial policy and value weights, averages gradients over the ranks after every backward pass (before the
gradient clip) and averages the KL of the adaptive learning rate. This module does the rest: the process
group, the rank's device and seeds, its share of the tasks, the run's metrics pooled over all ranks, and a stop
that every rank agrees on; what touches skrl's own distributed state (telling it the run, pooling its
observation scalers) is `skrl_distributed.py`, the one module that reads skrl's private fields. Only rank 0
writes the run directory, its checkpoints and logs, and shows a progress bar.

skrl 2.1 calls `init_process_group("nccl")` while it is imported whenever WORLD_SIZE > 1, which fails on
CPU-only machines. `init_distributed` therefore creates the process group itself (gloo on CPU, nccl on CUDA)
and then imports skrl with WORLD_SIZE hidden, so it must run before anything imports skrl; the CLI calls it
before it imports a training loop. This module does not import skrl at import time for the same reason.
"""

from __future__ import annotations

import atexit
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import torch
import torch.distributed as dist

from bidexhd.algorithms.skrl_distributed import pool_scalers, skrl_not_distributed, tell_skrl

T = TypeVar("T")


@dataclass(frozen=True)
class DistributedContext:
    """Where this process stands in the run; rank 0 of world size 1 for a plain single-process run."""

    rank: int = 0
    """Global rank (torchrun's RANK), 0 … world_size − 1."""
    local_rank: int = 0
    """Rank on this node (LOCAL_RANK): the index of this process's GPU."""
    world_size: int = 1
    """Processes in the run (WORLD_SIZE)."""
    local_world_size: int = 1
    """Processes on this node (LOCAL_WORLD_SIZE): they share its CPU cores."""
    device: str = "cpu"
    """This rank's torch device: cuda:LOCAL_RANK for a CUDA run, else the device asked for."""

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the one process that writes the run directory and shows progress."""
        return self.rank == 0

    def seed(self, seed: int) -> int:
        """The run's seed on rank 0, a seed of its own on every other rank, so the ranks explore differently."""
        if self.rank == 0:
            return seed
        return int(np.random.SeedSequence((seed, self.rank)).generate_state(1)[0])

    def rank_tasks(self, tasks: Sequence[T], num_envs: int) -> list[T]:
        """The task list rotated so that env i of this rank runs task (rank·num_envs + i) mod M: together the
        ranks cover the tasks as one process with world_size·num_envs envs would, rather than all repeating
        the first num_envs."""
        offset = (self.rank * num_envs) % len(tasks)
        return [*tasks[offset:], *tasks[:offset]]

    def rollout_threads(self, nthread: int | None) -> int | None:
        """MuJoCo threads: as asked, or, when unset in a run of several processes per node, this process's
        share of the node's cores (all of them for each process would oversubscribe the node)."""
        if nthread is not None or self.local_world_size == 1:
            return nthread
        return max(1, (os.cpu_count() or 1) // self.local_world_size)

    # ---- collectives: every rank must call these at the same point, in the same order ----------------------
    def collective_device(self) -> torch.device:
        """Where collectives' tensors live: the rank's GPU under nccl, the CPU under gloo."""
        return torch.device(self.device) if dist.get_backend() == "nccl" else torch.device("cpu")

    def summed(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Each number summed over the ranks; values may be numbers or {name: number} one level down."""
        if not self.distributed:
            return dict(values)
        flat = {(k, s): float(x) for k, v in values.items() for s, x in (v.items() if isinstance(v, Mapping)
                                                                         else [(None, v)])}
        total = torch.tensor(list(flat.values()), dtype=torch.float64, device=self.collective_device())
        dist.all_reduce(total)
        result: dict[str, Any] = {}
        for (key, sub), value in zip(flat, total.tolist(), strict=True):
            if sub is None:
                result[key] = value
            else:
                result.setdefault(key, {})[sub] = value
        return result

    def averaged(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Each number's mean over the ranks (same shapes as `summed`)."""
        if not self.distributed:
            return dict(values)
        return {k: ({s: x / self.world_size for s, x in v.items()} if isinstance(v, dict) else v / self.world_size)
                for k, v in self.summed(values).items()}

    def any_rank(self, flag: bool) -> bool:
        """True on every rank when it is true on one: a stop request must end the same iteration everywhere, or
        the others wait forever in the next all-reduce."""
        return bool(self.summed({"flag": float(flag)})["flag"]) if self.distributed else flag

    def check_same(self, what: str, value: int) -> None:
        """Raise on every rank unless all ranks hold the same `value` (the iteration they start from: ranks that
        resumed from different checkpoints would wait for each other forever)."""
        if not self.distributed:
            return
        extremes = torch.tensor([value, -value], dtype=torch.float64, device=self.collective_device())
        dist.all_reduce(extremes, op=dist.ReduceOp.MAX)
        high, low = int(extremes[0]), -int(extremes[1])
        if high != low:
            raise RuntimeError(f"the ranks disagree on {what} ({low} to {high})")

    def gathered(self, items: list[T]) -> list[T]:
        """Every rank's items, rank 0's first, on every rank (small picklable objects: finished episodes)."""
        if not self.distributed:
            return items
        everyone: list[list[T] | None] = [None] * self.world_size
        dist.all_gather_object(everyone, items)
        return [item for part in everyone for item in part]

    def all_rows(self, x: torch.Tensor) -> torch.Tensor:
        """The rows of every rank's `x` (the same shape on every rank), rank 0's first."""
        if not self.distributed:
            return x
        local = x.contiguous().to(self.collective_device())
        parts = [torch.empty_like(local) for _ in range(self.world_size)]
        dist.all_gather(parts, local)
        return torch.cat(parts).to(x.device)

    def broadcast_module(self, module: torch.nn.Module) -> None:
        """Rank 0's parameters and buffers on every rank: each rank built its own from its own seed."""
        if self.distributed:
            for tensor in module.state_dict().values():  # views of the module's own storage: updated in place
                dist.broadcast(tensor, src=0)

    def average_gradients(self, module: torch.nn.Module) -> None:
        """Each gradient replaced by its mean over the ranks, in one all-reduce (what skrl does for its agents);
        call it between backward() and the gradient clip."""
        grads = [p.grad for p in module.parameters() if p.grad is not None]
        if not self.distributed or not grads:
            return
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat)
        flat /= self.world_size
        for grad, mean in zip(grads, flat.split([g.numel() for g in grads]), strict=True):
            grad.copy_(mean.view_as(grad))

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    # ---- skrl's side of the run (`skrl_distributed.py` touches its private state) ---------------------------
    @contextmanager
    def frozen_skrl_agents(self) -> Iterator[None]:
        """Build skrl agents that never learn (a student's teachers, loaded from their checkpoint on every rank)
        without skrl's start-up broadcast: the ranks may build different numbers of them (only the teachers of
        the groups their envs run), and mismatched collectives would hang."""
        if not self.distributed:
            yield
            return
        with skrl_not_distributed():
            yield

    def pool_scaler_statistics(self, modules: Mapping[str, Mapping[str, Any]]) -> None:
        """Make every skrl RunningStandardScaler among `modules` learn from the batches of all ranks.

        skrl updates a scaler from the local mini-batch only, so the ranks' observation statistics would drift
        apart and identical weights would see differently scaled inputs. A pre-forward hook turns each training
        call into an update with the statistics of the union of the ranks' batches (one all-reduce), so the
        scalers stay identical on all ranks and equal to one scaler that saw every batch."""
        if self.distributed:
            pool_scalers(modules, self.collective_device())


SINGLE_PROCESS = DistributedContext()


def init_distributed(device: str = "cpu") -> DistributedContext:
    """This process's place in the run from torchrun's variables, with the process group set up (gloo for CPU,
    nccl for CUDA) and skrl told. Idempotent; a plain single-process run gets rank 0 of 1 and `device`.

    Call it before anything imports skrl (see the module docstring)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return DistributedContext(device=device)
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    local_world_size = int(os.environ.get("LOCAL_WORLD_SIZE", str(world_size)))
    wanted = torch.device(device)
    backend = "nccl" if wanted.type == "cuda" else "gloo"
    if wanted.type == "cuda":
        if not torch.cuda.is_available() or torch.cuda.device_count() <= local_rank:
            raise RuntimeError(f"--device {device}: local rank {local_rank} needs GPU {local_rank}, but "
                               f"{torch.cuda.device_count()} GPU(s) are visible; start fewer processes per node")
        device = f"cuda:{local_rank}"  # one GPU per process, whatever index was asked for
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group(backend, rank=rank, world_size=world_size)
        atexit.register(_destroy_process_group)  # else gloo can abort the process at exit, its threads still alive
    elif dist.get_backend() != backend:
        raise RuntimeError(f"--device {device} needs the {backend} backend, but the process group already uses "
                           f"{dist.get_backend()} (skrl initialises nccl when it is imported first)")
    tell_skrl(rank, local_rank, world_size, device)
    return DistributedContext(rank, local_rank, world_size, local_world_size, device)


def _destroy_process_group() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()
