"""`bidexhd bench env`: environment steps/s against raw mujoco.rollout, side by side."""

from __future__ import annotations

import argparse
import os

from bidexhd.cli.output import print_json, print_table
from bidexhd.tasks.taskset import DEFAULT_TASKSET


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="measure simulation throughput")
    commands = bench.add_subparsers(dest="bench_command", required=True)
    env = commands.add_parser("env", help="BimanualEnv steps/s versus raw mujoco.rollout")
    env.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (`bidexhd tasks build`)")
    env.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    env.add_argument("--nthread", type=int, default=os.cpu_count() or 1)
    env.add_argument("--steps", type=int, default=50, help="control steps per timed run")
    env.add_argument("--repeats", type=int, default=3, help="timed runs per setting (median reported)")
    env.add_argument("--torch-threads", type=int, default=1,
                     help="torch threads (tiny per-env tensors gain nothing from more; they compete with MuJoCo)")
    env.add_argument("--backend", choices=("cpu", "warp"), default="cpu",
                     help="cpu: mujoco.rollout threads; warp: MuJoCo Warp, all tasks in one batched model")
    env.add_argument("--device", default="cpu", help="torch (and Warp) device: cpu or cuda")
    env.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                     help="EnvConfig override, dotted for nested fields (e.g. action_mode=residual); repeatable")
    env.add_argument("--json", action="store_true", help="print JSON")
    env.set_defaults(handler=bench_env_command)


def bench_env_command(args: argparse.Namespace) -> int:
    import torch

    from bidexhd.sim.bench import bench_env
    from bidexhd.sim.env_config import EnvConfig, apply_overrides
    from bidexhd.tasks.taskset import TaskSet
    from bidexhd.utils.overrides import parse_overrides

    torch.set_num_threads(args.torch_threads)
    config = apply_overrides(EnvConfig(), parse_overrides(args.env))

    taskset = TaskSet.load(args.taskset)
    results = [bench_env(taskset, n, args.nthread, args.steps, args.repeats, config=config, backend=args.backend,
                         device=args.device) for n in args.num_envs]
    if args.json:
        print_json({"backend": args.backend, "device": args.device, "results": [r.to_dict() for r in results]})
        return 0
    print_table(["num_envs", "threads", "env steps/s", "raw steps/s", "ratio"],
                [[r.num_envs, r.nthread, round(r.env_steps_per_s), round(r.raw_steps_per_s), r.ratio]
                 for r in results])
    return 0
