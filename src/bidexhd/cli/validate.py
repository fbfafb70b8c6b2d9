"""`bidexhd tasks validate`: retarget and replay every task, mark the invalid ones, write a report.

Splits are then recomputed over the valid tasks (invalid ones are in no split), as the paper splits the
tasks that pass its filters: see `bidexhd.tasks.splits`.

Registered by `bidexhd.cli.tasks.register` through `add_parser`. Simulation modules are imported by the
handler only, so `bidexhd --help` stays fast.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

from bidexhd.cli.config_flags import FlagSpec, add_config_flags, config_from_args
from bidexhd.cli.output import print_json, print_table
from bidexhd.tasks.taskset import EXCLUDED, SPLITS

EMBODIMENTS = ("floating", "arm")
REPLAY_FLAGS = {"penetration_threshold": FlagSpec(flag="--penetration"),
                "palm_error_threshold": FlagSpec(flag="--palm-error")}
"""ReplayConfig's flags that keep their shorter names."""
REPLAY_SKIP = ("retarget",)
"""ReplayConfig's fields without a flag: the retargeting is the task set's."""


def add_replay_flags(parser: argparse.ArgumentParser) -> None:
    from bidexhd.sim.replay import ReplayConfig  # deferred: it imports MuJoCo

    add_config_flags(parser, ReplayConfig, REPLAY_FLAGS, skip=REPLAY_SKIP)


def add_parser(commands: argparse._SubParsersAction, default_taskset: str) -> None:
    parser = commands.add_parser(
        "validate", help="replay retargeted hands against the demonstrations and mark invalid tasks",
        description="Retarget the human hands to the robot (mink IK), replay each task kinematically and mark "
                    "tasks invalid when a hand penetrates an object or cannot reach its palm targets. The task "
                    "set is rewritten with the marks and with Train / Test Comb / Test New recomputed over the "
                    "valid tasks; <stem>.<embodiment>.validation.json/.md are written.")
    parser.add_argument("taskset", nargs="?", default=default_taskset, help="task-set file (.npz)")
    parser.add_argument("--embodiment", choices=EMBODIMENTS, default="floating", help="robot to replay")
    parser.add_argument("--report", help="folder for the report files (default: next to the task set)")
    parser.add_argument("--out", help="write the marked task set here instead of over TASKSET")
    parser.add_argument("--task", action="append", default=[], help="only this task id; repeatable")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.defer(add_replay_flags)
    parser.set_defaults(handler=validate_command)


def reason_kind(part: str) -> str:
    """'reach: left palm misses …' -> 'reach: left palm': one group per check and side."""
    return " ".join(part.split()[:3])


def grouped_reasons(reports) -> dict[str, int]:
    counts = Counter(reason_kind(part) for r in reports if not r.valid for part in r.reason.split("; "))
    return dict(counts.most_common())


def validate_command(args: argparse.Namespace) -> int:
    from bidexhd.sim.replay import ReplayConfig, mark_tasks, validate_taskset, write_reports
    from bidexhd.sim.scene import SceneConfig
    from bidexhd.tasks.splits import reassign_splits
    from bidexhd.tasks.taskset import TaskSet

    path = Path(args.taskset)
    taskset = TaskSet.load(path)
    tasks = [taskset.task(task_id) for task_id in args.task] if args.task else taskset.tasks
    config = config_from_args(ReplayConfig, args, skip=REPLAY_SKIP)
    start = time.perf_counter()
    reports = validate_taskset(taskset, SceneConfig(embodiment=args.embodiment), config, tasks,
                               show_progress=not args.json)
    elapsed = time.perf_counter() - start
    mark_tasks(taskset, reports)
    split_changes = reassign_splits(taskset)
    split_counts = {s: sum(t.split == s for t in taskset.tasks) for s in (*SPLITS, EXCLUDED)}
    out = Path(args.out) if args.out else path
    taskset.save(out)
    stem = f"{out.name.removesuffix('.npz')}.{args.embodiment}"
    files = write_reports(reports, Path(args.report) if args.report else out.parent, stem, config)
    valid = sum(r.valid for r in reports)
    if args.json:
        print_json({"taskset": str(out), "embodiment": args.embodiment, "tasks": len(reports), "valid": valid,
                    "invalid_reasons": grouped_reasons(reports), "seconds": elapsed,
                    "splits": split_counts,
                    "split_changes": {k: list(v) for k, v in split_changes.items()},
                    "report": [str(f) for f in files], "reports": [vars(r) for r in reports]})
        return 0
    print_table(["task id", "valid", "max pen. (cm)", "palm err. max (cm)", "reason"],
                [[r.task_id, r.valid, 100 * r.max_penetration, 100 * r.palm_error_max, r.reason[:90]]
                 for r in reports])
    print(f"\n{valid} of {len(reports)} tasks valid ({args.embodiment}, {elapsed:.1f} s)")
    for kind, count in grouped_reasons(reports).items():
        print(f"  {count:3d} × {kind}")
    print("splits over the valid tasks: " + " / ".join(f"{n} {s.replace('_', ' ')}" for s, n in split_counts.items())
          + f" ({len(split_changes)} tasks changed split)")
    for task_id, (old, new) in split_changes.items():
        print(f"  {task_id}: {old} -> {new}")
    print(f"task set written to {out}; report: {', '.join(map(str, files))}")
    return 0
