"""`bidexhd quickstart`: the main job. Today it constructs the default benchmark's task set and prints
its summary; simulation, training and reports join as those stages land."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.cli.tasks import print_summary
from bidexhd.datasets.sources import SourceOptions, load_source
from bidexhd.tasks.builder import build_taskset


def register(subparsers: argparse._SubParsersAction) -> None:
    quickstart = subparsers.add_parser("quickstart", help="run the pipeline on the default benchmark")
    quickstart.add_argument("--out", default="runs/quickstart", help="output folder")
    quickstart.add_argument("--benchmark", default="grab_default", help="benchmark name or JSON path")
    quickstart.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    registry = AssetRegistry()
    start = time.perf_counter()
    print(f"[1/1] task construction: benchmark '{args.benchmark}' (real GRAB motions)")
    name, demos, failures = load_source("benchmark", SourceOptions(benchmark=args.benchmark), registry)
    taskset = build_taskset(demos, name, registry, rejected=failures)
    path = taskset.save(out / "tasks.npz")
    print_summary(taskset)
    print(f"\ntask set: {path}\nquickstart finished in {time.perf_counter() - start:.1f} s")
    return 0
