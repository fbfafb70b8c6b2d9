"""Environment throughput against raw `mujoco.rollout` on the same models, chunks and threads."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import torch

from bidexhd.sim.bench_config import BenchConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet


@dataclass
class EnvBenchResult:
    num_envs: int
    nthread: int
    env_steps_per_s: float
    raw_steps_per_s: float

    @property
    def ratio(self) -> float:
        return self.env_steps_per_s / self.raw_steps_per_s

    def to_dict(self) -> dict:
        return {"num_envs": self.num_envs, "nthread": self.nthread, "env_steps_per_s": self.env_steps_per_s,
                "raw_steps_per_s": self.raw_steps_per_s, "ratio": self.ratio}


def bench_env(taskset: TaskSet, num_envs: int, nthread: int, steps: int = BenchConfig.steps,
              repeats: int = BenchConfig.repeats, config: EnvConfig | None = None, seed: int = BenchConfig.seed,
              backend: str = BenchConfig.backend, device: str = BenchConfig.device) -> EnvBenchResult:
    """Median control steps/s (summed over envs) of env.step and of the bare physics, alternated per repeat
    so that both see the same machine load. Both wait for the device (the env reads its step's results). The
    bare physics replays the controls the env applied, from the same start, so that both step the same
    trajectories (contacts make some states several times dearer than others)."""
    env = BimanualEnv(taskset, num_envs, backend=backend, nthread=nthread, config=config, tasks=taskset.select(),
                      device=device)
    generator = torch.Generator().manual_seed(seed)
    actions = [{s: torch.rand(num_envs, env.action_size, generator=generator) * 2 - 1 for s in env.agents}
               for _ in range(steps)]
    controls = _applied_controls(env, actions, seed)  # the raw run replays them: the same physics work
    env_rates, raw_rates = [], []
    for _ in range(repeats):
        env.reset(seed=seed)
        start = time.perf_counter()
        for action in actions:
            env.step(action)
        env_rates.append(num_envs * steps / (time.perf_counter() - start))
        env.reset(seed=seed)
        start = time.perf_counter()
        for ctrl in controls:
            env.physics.step(ctrl)
        raw_rates.append(num_envs * steps / (time.perf_counter() - start))
    env.close()
    return EnvBenchResult(num_envs, env.physics.nthread, statistics.median(env_rates), statistics.median(raw_rates))


def _applied_controls(env: BimanualEnv, actions: list[dict[str, torch.Tensor]], seed: int) -> list:
    """The ctrl arrays env.step hands the physics for `actions` from reset(seed) (smoothed joint targets)."""
    applied, step = [], env.physics.step

    def recording(ctrl):
        applied.append(ctrl.copy())
        return step(ctrl)

    env.physics.step = recording
    try:
        env.reset(seed=seed)
        for action in actions:
            env.step(action)
    finally:
        env.physics.step = step
    return applied
