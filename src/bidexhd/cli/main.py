"""Entry point of the `bidexhd` command."""

from __future__ import annotations

import argparse
import sys

from bidexhd import __version__
from bidexhd.cli import bench, data, evaluate, quickstart, render, report, reproduce, rollout, tasks, train, view


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bidexhd", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"bidexhd {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for module in (quickstart, data, tasks, bench, train, evaluate, rollout, render, view, report, reproduce):
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as error:
        print(f"bidexhd: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
