"""Entry point of the `bidexhd` command."""

from __future__ import annotations

import argparse
import os
import sys

from bidexhd import __version__
from bidexhd.cli import bench, data, evaluate, quickstart, render, report, reproduce, rollout, tasks, train, view
from bidexhd.cli.config_flags import DeferredFlagsParser
from bidexhd.cli.failure import one_line

DEBUG_ENV = "BIDEXHD_DEBUG"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bidexhd", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"bidexhd {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help=f"show the traceback of an error instead of one line (or set {DEBUG_ENV}=1)")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=DeferredFlagsParser)
    for module in (quickstart, data, tasks, bench, train, evaluate, rollout, render, view, report, reproduce):
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from bidexhd.sim.mujoco_warnings import MujocoWarnings

    try:
        with MujocoWarnings() as warnings:  # no MUJOCO_LOG.TXT in the cwd, no stderr line per blow-up
            code = int(args.handler(args) or 0)
        if warnings.count:
            print(f"bidexhd: {warnings.summary()}", file=sys.stderr)
        return code
    except Exception as error:  # KeyboardInterrupt is no Exception: Ctrl-C keeps Python's own handling
        if args.debug or os.environ.get(DEBUG_ENV, "") not in ("", "0"):
            raise
        print(f"bidexhd: error: {one_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
