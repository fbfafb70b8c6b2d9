"""What `BimanualEnv.step` costs besides the physics: the physics is stubbed out (the state stays put), and the
env's own stages are timed per call, with the torch post-step and with the fused (numba) one. Optionally
compares the eager reward with `torch.compile`.

Usage: .venv/bin/python benchmarks/env_overhead.py --taskset /tmp/tasks.npz [--num-envs 16 64] [--compile-reward]
Medians over `--repeats` × 50 steps, one torch thread, random actions.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.reward import RewardConfig, side_reward
from bidexhd.tasks.taskset import TaskSet

STAGES = {False: ("_controls", "_read", "_rewards", "_fell", "_observations"),
          True: ("_controls", "_post_step", "_observations")}


def stage_costs(taskset: TaskSet, num_envs: int, repeats: int, fused: bool) -> dict[str, float]:
    """Median µs per call of env.step (physics stubbed) and of each of its stages, with the fused CPU step or the
    torch code."""
    env = BimanualEnv(taskset, num_envs, nthread=1, tasks=taskset.select(),
                      config=EnvConfig(fused_cpu_step=fused))
    generator = torch.Generator().manual_seed(0)
    actions = [{s: torch.rand(num_envs, 22, generator=generator) * 2 - 1 for s in env.agents} for _ in range(50)]
    env.reset(seed=0)
    for action in actions[:5]:
        env.step(action)
    env.physics.step = lambda ctrl: np.zeros(num_envs, dtype=bool)
    times: dict[str, list[float]] = {name: [] for name in ("step", *STAGES[fused])}
    for name in STAGES[fused]:
        method = getattr(env, name)

        def timed(*args, _method=method, _name=name, **kwargs):
            start = time.perf_counter()
            out = _method(*args, **kwargs)
            times[_name].append(time.perf_counter() - start)
            return out

        setattr(env, name, timed)
    for _ in range(repeats):
        for action in actions:
            start = time.perf_counter()
            env.step(action)
            times["step"].append(time.perf_counter() - start)
    env.close()
    return {name: statistics.median(values) * 1e6 for name, values in times.items()}


def reward_compile_speedup(rows: int, calls: int = 200) -> tuple[float, float, float]:
    """(eager µs, compiled µs, compile s) of `side_reward` on `rows` random rows."""
    config, unit = RewardConfig(), lambda n: torch.nn.functional.normalize(torch.rand(n, 4), dim=1)
    kwargs = dict(wrist_pos=torch.rand(rows, 3), fingertip_pos=torch.rand(rows, 4, 3), grasp_centre=torch.rand(rows, 3),
                  object_pos=torch.rand(rows, 3), object_quat=unit(rows), reference_pos=torch.rand(rows, 3),
                  reference_quat=unit(rows), initial_pos=torch.rand(rows, 3), track_target=torch.rand(rows, 3),
                  stage2=torch.rand(rows) > 0.5, geometric_centre=torch.rand(rows, 3))

    def median_us(fn) -> float:
        for _ in range(5):
            fn(config, **kwargs)
        samples = []
        for _ in range(calls):
            start = time.perf_counter()
            fn(config, **kwargs)
            samples.append(time.perf_counter() - start)
        return statistics.median(samples) * 1e6

    eager = median_us(side_reward)
    start = time.perf_counter()
    compiled = torch.compile(side_reward, dynamic=False)
    compiled(config, **kwargs)
    compile_s = time.perf_counter() - start
    return eager, median_us(compiled), compile_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", required=True)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--repeats", type=int, default=6)
    parser.add_argument("--compile-reward", action="store_true", help="also time torch.compile of the reward")
    args = parser.parse_args()
    torch.set_num_threads(1)
    taskset = TaskSet.load(args.taskset)
    for n in args.num_envs:
        for fused in (False, True):
            costs = stage_costs(taskset, n, args.repeats, fused)
            label = "fused" if fused else "torch"
            print(f"num_envs {n} {label}: " + "  ".join(f"{name} {us:.0f} µs" for name, us in costs.items()))
    if args.compile_reward:
        eager, compiled, seconds = reward_compile_speedup(2 * args.num_envs[0])
        print(f"side_reward on {2 * args.num_envs[0]} rows: eager {eager:.0f} µs, compiled {compiled:.0f} µs "
              f"({eager / compiled:.1f}x), compile {seconds:.0f} s")


if __name__ == "__main__":
    main()
