"""`bidexhd bench env`: environment steps/s against raw mujoco.rollout, side by side."""

from __future__ import annotations

import argparse

from bidexhd.cli.config_flags import add_config_flags, config_from_args
from bidexhd.cli.output import print_json, print_table
from bidexhd.sim.bench_config import BenchConfig
from bidexhd.tasks.taskset import DEFAULT_TASKSET


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="measure simulation throughput")
    commands = bench.add_subparsers(dest="bench_command", required=True)
    env = commands.add_parser("env", help="BimanualEnv steps/s versus raw mujoco.rollout")
    env.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (`bidexhd tasks build`)")
    add_config_flags(env, BenchConfig)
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

    bench = config_from_args(BenchConfig, args)
    torch.set_num_threads(bench.torch_threads)
    config = apply_overrides(EnvConfig(), parse_overrides(args.env))

    taskset = TaskSet.load(args.taskset)
    results = [bench_env(taskset, n, bench.nthread, bench.steps, bench.repeats, config=config, seed=bench.seed,
                         backend=bench.backend, device=bench.device) for n in bench.num_envs]
    if args.json:
        print_json({"backend": bench.backend, "device": bench.device, "results": [r.to_dict() for r in results]})
        return 0
    print_table(["num_envs", "threads", "env steps/s", "raw steps/s", "ratio"],
                [[r.num_envs, r.nthread, round(r.env_steps_per_s), round(r.raw_steps_per_s), r.ratio]
                 for r in results])
    return 0
