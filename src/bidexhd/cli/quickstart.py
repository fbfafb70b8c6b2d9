"""`bidexhd quickstart`: the main job on the default benchmark. Today: construct the task set from the real
GRAB motions, then retarget and replay every task to mark the infeasible ones; training, distillation and
the report join as those stages land."""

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
    from bidexhd.sim.replay import ReplayConfig, mark_tasks, validate_taskset, write_reports

    out = Path(args.out)
    registry = AssetRegistry()
    start = time.perf_counter()
    print(f"[1/2] task construction: benchmark '{args.benchmark}' (real GRAB motions)")
    name, demos, failures = load_source("benchmark", SourceOptions(benchmark=args.benchmark), registry)
    taskset = build_taskset(demos, name, registry, rejected=failures)
    print_summary(taskset)
    print("\n[2/2] retargeting and replay validation (floating wrists)")
    config = ReplayConfig()
    reports = validate_taskset(taskset, config=config)
    mark_tasks(taskset, reports)
    report_paths = write_reports(reports, out, "tasks", config)
    path = taskset.save(out / "tasks.npz")
    print(f"{sum(r.valid for r in reports)} of {len(reports)} tasks pass replay validation; report: {report_paths[1]}")
    print(f"\ntask set: {path}\nquickstart finished in {time.perf_counter() - start:.1f} s")
    return 0
