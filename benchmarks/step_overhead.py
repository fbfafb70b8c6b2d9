"""The env's own work per control step, apart from the physics (BENCHMARKS.md, issue 14, session 19).

Two measures that the machine's noise disturbs less than `bench env`'s env/raw ratio:
- `own`: env.step minus the physics step inside it, median over the steps (since session 20 the physics step
  includes the post-step kernel, which runs in the physics' threads, so `own` is the work outside that call);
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
    from bidexhd.sim.env import BimanualEnv
    from bidexhd.sim.env_config import EnvConfig

    env = BimanualEnv(taskset, num_envs, nthread=2, config=EnvConfig(), tasks=taskset.select())
    physics_step, spent = env.physics.step, []

    def timed(ctrl, **options):
        start = time.perf_counter()
        blown = physics_step(ctrl, **options)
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
    f, n = env._fused, num_envs
    out, envs, blown = f._outputs(), np.arange(n), np.zeros(n, np.bool_)
    f._episode_step = env.episode_step.numpy().copy()  # the timed calls advance a copy of the episode clock

    def post_step():
        return f._kernel(True, envs, out, blown)

    post_step()
    batches = []
    for _ in range(15):
        start = time.perf_counter()
        for _ in range(100):
            post_step()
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
