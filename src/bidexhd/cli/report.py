"""`bidexhd report`: Table 1, the appendix tables, learning curves and rollouts as Markdown and one HTML page."""

from __future__ import annotations

import argparse

from bidexhd.cli.config_flags import add_config_flags, config_from_args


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
    report.add_argument("--no-progress", action="store_true", help="no progress bar")
    report.defer(add_report_flags)
    report.set_defaults(handler=report_command)


REPORT_SKIP = ("rollout_render", "show_progress")
"""ReportOptions' fields without a flag: the videos keep their size, and --no-progress is the progress switch."""


def add_report_flags(parser: argparse.ArgumentParser) -> None:
    from bidexhd.report.build import ReportOptions  # deferred: the report's modules import matplotlib and MuJoCo

    add_config_flags(parser, ReportOptions, skip=REPORT_SKIP)


def report_command(args: argparse.Namespace) -> int:
    from bidexhd.cli.run_dirs import writable_folder
    from bidexhd.report.build import ReportOptions, build_report

    options = config_from_args(ReportOptions, args, skip=REPORT_SKIP, show_progress=not args.no_progress)
    files = build_report(args.runs, writable_folder(args.out), options)
    print(f"wrote {files.markdown} and {files.html}")
    return 0
