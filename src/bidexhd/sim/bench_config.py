"""What `bidexhd bench env` times: the defaults of its flags and of `sim.bench.bench_env`."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Literal


@dataclass(kw_only=True)
class BenchConfig:
    num_envs: tuple[int, ...] = (16, 64, 256)
    """Batch sizes to time, one after another."""
    nthread: int = field(default_factory=lambda: os.cpu_count() or 1)
    """MuJoCo rollout threads (default: every core)."""
    steps: int = 50
    """Control steps per timed run."""
    repeats: int = 3
    """Timed runs per batch size, the env's and the bare physics' alternated; their medians are reported."""
    torch_threads: int = 1
    """Torch threads: tiny per-env tensors gain nothing from more, and they compete with MuJoCo's."""
    backend: Literal["cpu", "warp"] = "cpu"
    """cpu: mujoco.rollout threads; warp: MuJoCo Warp, all tasks in one batched model."""
    device: str = "cpu"
    """Torch (and Warp) device: cpu or cuda."""
    seed: int = 0
    """Seed of the random actions and of the resets."""
