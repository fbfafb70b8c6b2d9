"""`bidexhd tasks build|list|show`: construct task sets and look inside them."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bidexhd.assets.registry import AssetRegistry
from bidexhd.cli.config_flags import DeferredFlagsParser, FlagSpec, add_config_flags, config_from_args
from bidexhd.cli.data import add_source_arguments, source_name, source_options
from bidexhd.cli.output import parse_group, print_json, print_table
from bidexhd.cli.validate import add_parser as add_validate_parser
from bidexhd.datasets.sources import load_source
from bidexhd.tasks.builder import build_taskset
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.taskset import DEFAULT_TASKSET, SPLITS, TaskSet

BUILD_FLAGS = {"groups": FlagSpec(flag="--group", parse=parse_group, repeat=True, metavar='"(VERB, TOOL, OBJECT)"')}
BUILD_SKIP = ("seed",)
"""TaskBuildConfig's seed is the source's `--seed`: one seed makes the motions and samples the task set."""


def register(subparsers: argparse._SubParsersAction) -> None:
    tasks = subparsers.add_parser("tasks", help="build, list and show task sets")
    commands = tasks.add_subparsers(dest="tasks_command", required=True, parser_class=DeferredFlagsParser)
    build = commands.add_parser("build", help="construct a task set from demonstrations")
    add_source_arguments(build)
    build.add_argument("--out", default=DEFAULT_TASKSET, help="task-set file to write")
    add_config_flags(build, TaskBuildConfig, BUILD_FLAGS, skip=BUILD_SKIP)
    build.add_argument("--json", action="store_true", help="print JSON")
    build.set_defaults(handler=build_command)
    list_parser = commands.add_parser("list", help="list the tasks of a task set")
    list_parser.add_argument("taskset", nargs="?", default=DEFAULT_TASKSET)
    list_parser.add_argument("--split", choices=SPLITS)
    list_parser.add_argument("--group", type=parse_group)
    list_parser.add_argument("--json", action="store_true", help="print JSON")
    list_parser.set_defaults(handler=list_command)
    show = commands.add_parser("show", help="show one task")
    show.add_argument("task_id", help="task id as printed by `bidexhd tasks list`")
    show.add_argument("--taskset", default=DEFAULT_TASKSET)
    show.add_argument("--json", action="store_true", help="print JSON")
    show.set_defaults(handler=show_command)
    add_validate_parser(commands, DEFAULT_TASKSET)


def build(args: argparse.Namespace) -> tuple[TaskSet, float]:
    registry = AssetRegistry(args.taco_root)
    name, demos, failures = load_source(source_name(args), source_options(args), registry, not args.json)
    config = config_from_args(TaskBuildConfig, args, skip=BUILD_SKIP, seed=args.seed)
    start = time.perf_counter()
    taskset = build_taskset(demos, name, registry, config, failures, show_progress=not args.json)
    elapsed = time.perf_counter() - start
    taskset.save(args.out)
    return taskset, elapsed


def summary_rows(taskset: TaskSet) -> list[list]:
    rows = []
    for group, counts in sorted(taskset.split_counts().items()):
        tools = {t.tool_mesh for t in taskset.select(group)}  # instances, as the paper's table counts them
        objects = {t.object_mesh for t in taskset.select(group)}
        rows.append([group, sum(counts.values()), *(counts.get(s, 0) for s in SPLITS), len(tools), len(objects)])
    return rows


def print_summary(taskset: TaskSet) -> None:
    rows = summary_rows(taskset)
    total = ["total", sum(r[1] for r in rows), *(sum(r[i] for r in rows) for i in (2, 3, 4)), "", ""]
    print_table(["sub-task group", "all", "train", "test comb", "test new", "tools", "objects"], [*rows, total])
    print(f"\n{len(taskset.tasks)} tasks in {len(taskset.groups())} groups, "
          f"{len({g[0] for g in taskset.groups()})} categories; {len(taskset.rejected)} demonstrations rejected")
    for reason in taskset.rejected:
        print(f"  rejected: {reason}")


def build_command(args: argparse.Namespace) -> int:
    taskset, elapsed = build(args)
    if args.json:
        print_json({"taskset": str(Path(args.out)), "name": taskset.name, "tasks": len(taskset.tasks),
                    "groups": [{"group": r[0], "all": r[1], "train": r[2], "test_comb": r[3], "test_new": r[4]}
                               for r in summary_rows(taskset)],
                    "rejected": taskset.rejected, "build_seconds": elapsed})
        return 0
    print_summary(taskset)
    print(f"task set written to {args.out} (construction {elapsed:.2f} s)")
    return 0


def list_command(args: argparse.Namespace) -> int:
    taskset = TaskSet.load(args.taskset)
    tasks = taskset.select(args.group, args.split, valid_only=False)
    if args.json:
        print_json({"name": taskset.name, "tasks": [t.scalars() for t in tasks]})
        return 0
    print_table(["task id", "group", "split", "ref", "end", "valid"],
                [[t.task_id, t.group, t.split, t.reference, t.end, t.valid] for t in tasks])
    return 0


def show_command(args: argparse.Namespace) -> int:
    taskset = TaskSet.load(args.taskset)
    task = taskset.task(args.task_id)
    details = {**task.scalars(), "offset": task.offset, "frames": task.num_frames,
               "track_length": task.track_length,
               "reference_tool_pos": task.trajectory["tool_pos"][task.reference],
               "reference_object_pos": task.trajectory["object_pos"][task.reference],
               **task.centres}
    for role, mesh_id in (("tool", task.tool_mesh), ("object", task.object_mesh)):
        asset = taskset.assets[mesh_id]
        details[f"{role}_asset"] = {"mesh_id": mesh_id, "mass_kg": asset.mass, "mass_rule": asset.mass_rule,
                                    "convex_pieces": len(asset.convex_pieces),
                                    "decomposition": asset.decomposition}
    if args.json:
        print_json(details)
        return 0
    for key, value in details.items():
        if isinstance(value, np.ndarray):
            value = np.array2string(value, precision=4)
        print(f"{key:>22}: {value}")
    return 0
