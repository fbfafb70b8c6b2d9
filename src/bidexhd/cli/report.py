"""`bidexhd report`: Table 1, the appendix tables, learning curves and rollouts as Markdown and one HTML page."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    report = subparsers.add_parser(
        "report", help="write a Markdown + HTML report of training runs",
        description="Read run directories (config.json, metrics.csv, evaluation.json from `bidexhd evaluate`) or "
                    "evaluation JSON files and write OUT/report.md and a self-contained OUT/report.html: Table 1 "
                    "beside the paper's numbers first, every cell with a 95 % bootstrap interval, its episode count "
                    "and, for several seeds of a row, mean ± sd. Evaluations of different task sets, ε sets or "
                    "task-suite versions are refused.")
    report.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories or evaluation JSON files")
    report.add_argument("--out", default="runs/report", help="report folder (default runs/report)")
    report.add_argument("--title", default="BiDexHD results")
    report.add_argument("--budget", default=None, help="a sentence stating the runs' compute budget")
    report.add_argument("--rollouts", type=int, default=3, help="tasks to render rollout GIFs of (0: none)")
    report.add_argument("--no-progress", action="store_true", help="no progress bar")
    report.set_defaults(handler=report_command)


def report_command(args: argparse.Namespace) -> int:
    from bidexhd.cli.run_dirs import writable_folder
    from bidexhd.report.build import ReportOptions, build_report

    files = build_report(args.runs, writable_folder(args.out), ReportOptions(title=args.title, budget=args.budget,
                                                            rollouts=args.rollouts,
                                                            show_progress=not args.no_progress))
    print(f"wrote {files.markdown} and {files.html}")
    return 0
