"""`bidexhd reproduce`: every Table 1 row on every group (teachers, ablations, students, BC), evaluated, reported."""

from __future__ import annotations

import argparse

from bidexhd.cli.output import parse_group, print_table
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.tasks.taskset import DEFAULT_TASKSET


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "reproduce", help="run the paper's full protocol (resumable)",
        description="Train the five teacher rows of Table 1 on every sub-task group, distil the students (K = 0, 1, "
                    "2, 5 from IPPO teachers, K = 5 from PPO teachers) and BC per category, evaluate every run and "
                    "write the report. Stages that finished are skipped when the command runs again; an interrupted "
                    "training stage resumes from its latest checkpoint.")
    parser.add_argument("--config", choices=("paper", "cpu"), default="cpu",
                        help="paper: the paper's sizes (15000 teacher envs); cpu: scaled to one 2-core machine")
    parser.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (`bidexhd tasks build`)")
    parser.add_argument("--group", action="append", type=parse_group, default=None,
                        help='only this sub-task group, e.g. "(pour, vessel, vessel)"; repeatable (default: all)')
    parser.add_argument("--out", default=None, help="plan folder (default runs/reproduce-<config>)")
    parser.add_argument("--dry-run", action="store_true", help="list the stages and which are done; run nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(handler=reproduce_command)


def reproduce_command(args: argparse.Namespace) -> int:
    from bidexhd.reproduce.config import preset
    from bidexhd.reproduce.plan import build_plan, check_same_config, is_done, run_plan
    from bidexhd.reproduce.runners import RUNNERS

    config = preset(args.config, taskset=args.taskset, groups=tuple(args.group) if args.group else None)
    out = writable_folder(args.out or f"runs/reproduce-{args.config}")
    stages = build_plan(config, out)
    if args.dry_run:
        print_table(["stage", "kind", "run dir", "done"],
                    [[s.name, s.kind, str(s.run_dir), "yes" if is_done(out, s) else ""] for s in stages])
        return 0
    check_same_config(out, config)
    finished = run_plan(stages, out, RUNNERS, show_progress=not args.no_progress)
    return 0 if finished else 130
