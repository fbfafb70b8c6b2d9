"""The env's own work per control step, apart from the physics (BENCHMARKS.md, issue 14, session 19).

Two measures that the machine's noise disturbs less than `bench env`'s env/raw ratio:
- `own`: env.step minus the physics step inside it, median over the steps;
- `kernel`: the fused post-step alone (`fused_step.post_step`) on the env's state, fastest of 15 batches of 100 calls.

    PYTHONPATH=<src> .venv/bin/python benchmarks/step_overhead.py --num-envs 16 64 256
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def measure(taskset, num_envs: int, steps: int) -> tuple[float, float]:
    from bidexhd.sim import fused_step as kernel
    from bidexhd.sim.env import BimanualEnv
    from bidexhd.sim.env_config import EnvConfig
    from bidexhd.sim.observation_layout import QUANTITY_SIZE

    env = BimanualEnv(taskset, num_envs, nthread=2, config=EnvConfig(), tasks=taskset.select())
    physics_step, spent = env.physics.step, []

    def timed(ctrl):
        start = time.perf_counter()
        blown = physics_step(ctrl)
        spent.append(time.perf_counter() - start)
        return blown

    env.physics.step = timed
    generator = torch.Generator().manual_seed(0)
    env.reset(seed=0)
    own = []
    for step in range(steps + 20):
        actions = {s: torch.rand(num_envs, env.action_size, generator=generator) * 2 - 1 for s in env.agents}
        start = time.perf_counter()
        env.step(actions)
        if step >= 20:  # after the warm-up
            own.append(time.perf_counter() - start - spent[-1])
    f = env._fused
    rows, size, n = 2 * num_envs, env.observation_size, num_envs
    out = kernel.Outputs(np.empty((rows, QUANTITY_SIZE), np.float32), np.empty((rows, size), np.float32),
                         np.zeros((2, len(kernel.TERM_KEYS), n), np.float32), np.zeros((n, 1), np.bool_),
                         np.zeros((n, 1), np.bool_))
    arguments = (True, env.physics.state, env.physics.sensordata, f.params, f.layout, f.task, f.stages, f.metrics,
                 env.prev_action.numpy(), out, np.zeros(n, np.bool_), env.episode_step.numpy().copy(),
                 env.episode_limit.numpy(), f.reference)
    kernel.post_step(*arguments)
    batches = []
    for _ in range(15):
        start = time.perf_counter()
        for _ in range(100):
            kernel.post_step(*arguments)
        batches.append((time.perf_counter() - start) / 100)
    env.close()
    return statistics.median(own), min(batches)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", default="tasks/grab_validated.npz")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--steps", type=int, default=100, help="timed control steps per batch size")
    args = parser.parse_args()
    from bidexhd.tasks.taskset import TaskSet

    torch.set_num_threads(1)
    taskset = TaskSet.load(args.taskset)
    for n in args.num_envs:
        own, post_step = measure(taskset, n, args.steps)
        print(f"{n} envs: own {1e6 * own:.0f} us per step, post_step {1e6 * post_step:.0f} us")


if __name__ == "__main__":
    main()
