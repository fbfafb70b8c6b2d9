"""The DAgger student loop's throughput against the env alone, at the same envs (issue 12, item 6).

env-only: a `BimanualEnv` of the student run's envs (the category's taught Train tasks, the teachers' env
configuration) stepped with its teachers' actions; only `env.step` is timed (the labels are computed outside the
clock), `--env-steps` steps per repeat. student: `run_dagger` itself (the code `bidexhd train student` runs) for
`--warmup` + `--iterations` iterations, timed from one metrics row to the next (an iteration: observations, teacher
labels, student forward passes, env steps and the regression), the warm-up iterations dropped. Each repeat measures
env-only and then the student at each point count, one after the other, so that both see the same machine load; the
table gives medians over the repeats of env steps per second of wall time and per second of this process's CPU
time (the latter is the steadier number on a machine other jobs share: it leaves out the time the process waited
for a core). A second table splits the student loop's CPU time per iteration into its parts (observations, teacher
labels, the students' acting forward pass, env.step, the regression `imitate`, and the rest), timed by wrapping
those functions during the same runs.

Usage: .venv/bin/python benchmarks/student_loop.py --teachers RUN_DIR [--points 128 512] [--repeats 3]
       [--set learning_epochs=1 ...]   (StudentConfig overrides)
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch

from bidexhd.algorithms import dagger
from bidexhd.algorithms.dagger import run_dagger
from bidexhd.algorithms.run_log import RunLog
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.student_run import category_groups, group_tasks
from bidexhd.algorithms.teacher_pool import TeacherPool, load_teacher_runs, shared_env_config
from bidexhd.cli.net_widths import parse_net
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.overrides import parse_override


def student_config(args: argparse.Namespace, num_points: int) -> StudentConfig:
    fields = {f.name: f for f in dataclasses.fields(StudentConfig)}
    overrides = {}
    for text in args.set:
        key, value = parse_override(text)
        if key not in fields:
            raise ValueError(f"--set {text}: StudentConfig has no field '{key}'")
        overrides[key] = value
    return StudentConfig(category=args.category, teachers=tuple(args.teachers), taskset=args.taskset,
                         k_future=args.k_future, num_points=num_points, num_envs=args.num_envs,
                         iterations=args.warmup + args.iterations, checkpoint_interval=0,
                         hidden_sizes=parse_net(args.net), nthread=args.nthread,
                         torch_threads=args.torch_threads, **overrides)


class EnvOnly:
    """The student run's env and teachers; `rate()` times env.step alone under the teachers' actions."""

    def __init__(self, config: StudentConfig):
        runs = load_teacher_runs(config.teachers)
        taskset_path = config.taskset or runs[0].config.taskset
        taskset = TaskSet.load(taskset_path)
        taught = [tuple(r.config.group) for r in runs]
        groups = [g for g in category_groups(taskset, config.category, taskset_path) if g in taught]
        self.env = BimanualEnv(taskset, config.num_envs, nthread=config.nthread,
                               config=shared_env_config(runs, config.seed), tasks=group_tasks(taskset, groups, "train"))
        self.pool = TeacherPool(runs, self.env)
        self.obs, _ = self.env.reset(seed=config.seed)

    def rate(self, steps: int) -> tuple[float, float]:
        """(env steps per wall second, per CPU second) of `steps` env.step calls."""
        wall = cpu = 0.0
        for _ in range(steps):
            actions = self.pool.label(self.obs)
            started, started_cpu = time.perf_counter(), time.process_time()
            self.obs, *_ = self.env.step(actions)
            wall, cpu = wall + time.perf_counter() - started, cpu + time.process_time() - started_cpu
        return self.env.num_envs * steps / wall, self.env.num_envs * steps / cpu


PARTS = {"observe": (StudentObservations, "observe"), "label": (TeacherPool, "label"),
         "act": (dagger, "student_actions"), "env.step": (BimanualEnv, "step"), "imitate": (dagger, "imitate")}


def student_rate(config: StudentConfig, warmup: int) -> tuple[float, float, dict[str, float]]:
    """(env steps per wall second, per CPU second, CPU ms per iteration of each part of the loop), medians over the
    iterations of a short DAgger run after `warmup` iterations (the parts: means); each iteration timed from one
    metrics row to the next."""
    marks: list[tuple[float, float]] = []
    parts = dict.fromkeys(PARTS, 0.0)
    originals = {name: getattr(owner, attr) for name, (owner, attr) in PARTS.items()} | {"row": RunLog.row}

    def timed(name):
        def call(*args, **kwargs):
            started = time.process_time()
            try:
                return originals[name](*args, **kwargs)
            finally:
                parts[name] += time.process_time() - started
        return call

    def row(self, *args, **kwargs):
        marks.append((time.perf_counter(), time.process_time()))
        if len(marks) == warmup:  # the parts count from here on
            parts.update(dict.fromkeys(parts, 0.0))
        return originals["row"](self, *args, **kwargs)

    for name, (owner, attr) in PARTS.items():
        setattr(owner, attr, timed(name))
    RunLog.row = row
    try:
        with tempfile.TemporaryDirectory(prefix="student-loop-") as out:
            run_dagger(config, Path(out) / "run", show_progress=False)
    finally:
        for name, (owner, attr) in PARTS.items():
            setattr(owner, attr, originals[name])
        RunLog.row = originals["row"]
    steps = config.num_envs * config.rollouts
    spans = [(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(marks)][warmup - 1:]  # 1st: iteration 2
    measured = len(marks) - warmup
    per_iteration = {name: 1e3 * total / measured for name, total in parts.items()}
    per_iteration["rest"] = 1e3 * (marks[-1][1] - marks[warmup - 1][1]) / measured - sum(per_iteration.values())
    return (statistics.median(steps / wall for wall, _ in spans), statistics.median(steps / cpu for _, cpu in spans),
            per_iteration)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teachers", nargs="+", required=True, metavar="RUN_DIR")
    parser.add_argument("--taskset", default=None, help="default: the first teacher's")
    parser.add_argument("--category", default="lift")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--points", type=int, nargs="+", default=[128, 512])
    parser.add_argument("--k-future", type=int, default=5)
    parser.add_argument("--net", default="256,256", help="student head (the quickstart's: 256,256)")
    parser.add_argument("--iterations", type=int, default=5, help="measured DAgger iterations per repeat")
    parser.add_argument("--warmup", type=int, default=1, help="DAgger iterations dropped at the start (>= 1)")
    parser.add_argument("--env-steps", type=int, default=100, help="env-only steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nthread", type=int, default=1)
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="StudentConfig override")
    parser.add_argument("--json", default=None, help="also write the raw numbers here")
    args = parser.parse_args()
    if args.warmup < 1:
        parser.error("--warmup must be >= 1 (an iteration is timed from the row before it)")

    torch.set_num_threads(args.torch_threads)
    configs = {p: student_config(args, p) for p in args.points}
    env_only = EnvOnly(configs[args.points[0]])
    env_only.rate(args.env_steps)  # warm-up: compiled kernels, caches
    raw: dict[int, dict[str, list]] = {p: {"env": [], "student": []} for p in args.points}
    for repeat in range(args.repeats):
        for points, config in configs.items():
            raw[points]["env"].append(env_only.rate(args.env_steps))
            raw[points]["student"].append(student_rate(config, args.warmup))
            (env_wall, env_cpu), (wall, cpu, _) = raw[points]["env"][-1], raw[points]["student"][-1]
            print(f"repeat {repeat + 1}/{args.repeats}, {points} points: env-only {env_wall:.0f} / {env_cpu:.0f}, "
                  f"student {wall:.1f} / {cpu:.1f} env steps per wall / CPU second", flush=True)
    env_only.env.close()

    print(f"\n{args.num_envs} envs, K = {args.k_future}, head {args.net}, nthread {args.nthread}, torch threads "
          f"{args.torch_threads}, overrides {' '.join(args.set) or 'none'}; medians of {args.repeats} repeats, "
          f"env steps/s per wall second (per CPU second)")
    print("| points | env-only | student loop | ratio |")
    print("|---|---|---|---|")
    for points, values in raw.items():
        env = [statistics.median(v[i] for v in values["env"]) for i in (0, 1)]
        student = [statistics.median(v[i] for v in values["student"]) for i in (0, 1)]
        print(f"| {points} | {env[0]:.0f} ({env[1]:.0f}) | {student[0]:.1f} ({student[1]:.1f}) | "
              f"{student[0] / env[0]:.3f} ({student[1] / env[1]:.3f}) |")
    steps = args.num_envs * configs[args.points[0]].rollouts
    print(f"\nCPU ms per iteration ({steps} env steps), medians of the repeats:")
    print(f"| points | {' | '.join([*PARTS, 'rest'])} |")
    print(f"|---|{'---|' * (len(PARTS) + 1)}")
    for points, values in raw.items():
        cells = [statistics.median(v[2][name] for v in values["student"]) for name in [*PARTS, "rest"]]
        print(f"| {points} | {' | '.join(f'{c:.1f}' for c in cells)} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "raw": raw}, indent=2))


if __name__ == "__main__":
    main()
