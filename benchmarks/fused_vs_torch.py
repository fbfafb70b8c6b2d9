"""`bidexhd bench env` for the fused CPU post-step and the torch code, one after the other per batch size.

Usage: .venv/bin/python benchmarks/fused_vs_torch.py --taskset /tmp/tasks.npz [--num-envs 16 64 256] [--repeats 7]
"""

from __future__ import annotations

import argparse

import torch

from bidexhd.sim.bench import bench_env
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", required=True)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--nthread", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    torch.set_num_threads(1)
    taskset = TaskSet.load(args.taskset)
    print("num_envs  post-step  env steps/s  raw steps/s  ratio")
    for n in args.num_envs:
        for fused in (True, False):
            r = bench_env(taskset, n, args.nthread, steps=40, repeats=args.repeats,
                          config=EnvConfig(fused_cpu_step=fused))
            label = "fused" if fused else "torch"
            print(f"{n:<8}  {label:<9}  {r.env_steps_per_s:<11.0f}  {r.raw_steps_per_s:<11.0f}  {r.ratio:.3f}")


if __name__ == "__main__":
    main()
