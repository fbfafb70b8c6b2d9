"""`bidexhd quickstart`: the whole pipeline on one group of the default task suite — tasks from the real GRAB
motions, replay validation, an IPPO teacher, a DAgger student, evaluation of both, the report — sized by
`--budget` (small: about 7–12 minutes on 2 CPU cores). Running it again resumes where it stopped."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from bidexhd.cli.data import add_suite_alias
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.reproduce.plan import Stage


def register(subparsers: argparse._SubParsersAction) -> None:
    quickstart = subparsers.add_parser("quickstart", help="run the whole pipeline on a small part of the task suite",
                                       description=__doc__)
    quickstart.add_argument("--out", default="runs/quickstart", help="output folder")
    quickstart.add_argument("--suite", default="grab_default", help="task-suite name or definition JSON path")
    add_suite_alias(quickstart)
    quickstart.add_argument("--budget", choices=("small", "tiny"), default="small",
                            help="small: ~7-12 min on 2 cores; tiny: seconds, a smoke test whose numbers mean nothing")
    quickstart.add_argument("--no-progress", action="store_true", help="no progress bars")
    quickstart.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from bidexhd.reproduce.plan import check_same_config, run_plan
    from bidexhd.reproduce.quickstart import BUDGETS, quickstart_config, quickstart_stages
    from bidexhd.reproduce.runners import RUNNERS

    out, budget, start = writable_folder(args.out), BUDGETS[args.budget], time.perf_counter()
    stages = quickstart_stages(budget, out, args.suite)
    check_same_config(out, quickstart_config(budget, out / "tasks.npz"))
    runners = {**RUNNERS, "tasks": build_tasks_stage, "validate": validate_stage}
    if not run_plan(stages, out, runners, show_progress=not args.no_progress):
        return 130
    print(f"\nquickstart finished in {time.perf_counter() - start:.1f} s\nreport: {stages[-1].run_dir / 'report.html'}")
    return 0


def build_tasks_stage(stage: Stage, show_progress: bool) -> bool:
    """The task suite's task set (real GRAB motions); with `only_group`, only the taught group (its first `pairs`
    pairs when given).
    Stage settings written before the rename name the suite "benchmark"; they are read too."""
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.cli.tasks import print_summary
    from bidexhd.datasets.task_suite import build_demonstrations, load_suite
    from bidexhd.tasks.builder import build_taskset
    from bidexhd.tasks.config import TaskBuildConfig

    registry, settings = AssetRegistry(), stage.settings
    definition, config = load_suite(settings["suite"] if "suite" in settings else settings["benchmark"]), None
    pairs = settings["pairs"]
    if settings.get("only_group", False) or pairs is not None:
        group = tuple(settings["group"])
        kept = tuple(replace(g, pairs=g.pairs[:pairs] if pairs is not None else g.pairs)
                     for g in definition.groups if g.key == group)
        definition = replace(definition, groups=kept)
        # all pairs: the suite's own splits. A handful: half of the valid ones Train, so the other half can test
        # (splits are recomputed over the tasks that pass validation, which may drop some: any 2 valid tasks still
        # give a test task)
        config = (TaskBuildConfig(groups=[group]) if pairs is None else
                  TaskBuildConfig(groups=[group], min_group_size_for_test=2, train_fraction=0.5))
    demos, failures = build_demonstrations(definition, registry, show_progress)
    taskset = build_taskset(demos, definition.name, registry, config, rejected=failures, show_progress=show_progress)
    print_summary(taskset)
    taskset.save(stage.run_dir / "tasks.npz")
    return True


def validate_stage(stage: Stage, show_progress: bool) -> bool:
    """Retarget and replay every task (floating wrists); infeasible tasks are marked invalid in the task set."""
    from bidexhd.sim.replay import ReplayConfig, mark_tasks, validate_taskset, write_reports
    from bidexhd.tasks.splits import reassign_splits
    from bidexhd.tasks.taskset import TaskSet

    taskset, config = TaskSet.load(stage.settings["taskset"]), ReplayConfig()
    reports = validate_taskset(taskset, config=config, show_progress=show_progress)
    mark_tasks(taskset, reports)
    reassign_splits(taskset)  # splits are over the valid tasks only
    paths = write_reports(reports, stage.run_dir, "tasks", config)
    taskset.save(stage.settings["taskset"])
    print(f"{sum(r.valid for r in reports)} of {len(reports)} tasks pass replay validation; report: {paths[1]}")
    return True
