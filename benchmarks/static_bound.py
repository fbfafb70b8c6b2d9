"""The r2 a policy scores without tracking: both objects held still at x̂_0 from the stage switch on.

A teacher that meets stage 1 and then freezes scores, per task, the share of tracked indices whose targets both lie
within ε of x̂_0 (times its r1). Read a teacher's r2 / r1 against this bound: near it, the teacher holds the objects at
x̂_0 and does not follow the path; above it, it tracks. Prints per group (Train tasks, unweighted mean over tasks)
at every ε, and the mean over groups. With `--evaluations`, also each teacher's Train r2 at ε 0.1 beside the r2 of
freezing with the same stage-1 success (per task: the teacher's r1 × the task's static share, averaged like r2).

Usage: .venv/bin/python benchmarks/static_bound.py TASKSET [--split train] [--eps 0.05 0.075 0.1]
           [--evaluations EVAL.json ...]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from bidexhd.sim.metrics import DEFAULT_THRESHOLDS
from bidexhd.tasks.taskset import Task, TaskSet


def static_share(task: Task, eps: float) -> float:
    """Share of the task's tracked indices at which both objects' targets are within eps of their x̂_0."""
    near = np.ones(task.track_length, dtype=bool)
    for role in ("tool", "object"):
        path = task.tracked(f"{role}_pos")
        near &= np.linalg.norm(path - path[0], axis=1) <= eps
    return float(near.mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("taskset")
    parser.add_argument("--split", default="train")
    parser.add_argument("--eps", type=float, nargs="+", default=list(DEFAULT_THRESHOLDS))
    parser.add_argument("--evaluations", type=Path, nargs="*", default=[])
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    shares: dict[tuple, list[list[float]]] = defaultdict(list)
    for task in taskset.select(split=args.split):
        shares[task.group].append([static_share(task, eps) for eps in args.eps])
    header = " | ".join(f"ε {eps:g}" for eps in args.eps)
    print(f"| group | tasks | {header} |")
    print("|---|---|" + "---|" * len(args.eps))
    means = []
    for group in sorted(shares):
        values = np.mean(shares[group], axis=0)
        means.append(values)
        print(f"| ({', '.join(group)}) | {len(shares[group])} | " + " | ".join(f"{v:.3f}" for v in values) + " |")
    print("| mean of the groups | | " + " | ".join(f"{v:.3f}" for v in np.mean(means, axis=0)) + " |")
    if args.evaluations:
        compare_teachers(taskset, args.evaluations, args.split)


def compare_teachers(taskset: TaskSet, paths: list[Path], split: str, eps: float = 0.1) -> None:
    """Each evaluation's r1 and r2 at eps over its tasks of `split`, beside the r2 of freezing at x̂_0 with its r1."""
    print(f"\n| evaluation | group | r1 @ {eps:g} | r2 @ {eps:g} | freezing with that r1 | r2 / freezing |")
    print("|---|---|---|---|---|---|")
    for path in paths:
        result = json.loads(path.read_text())
        rows = result["splits"][split]["tasks"]
        if not rows:
            continue
        r1 = np.mean([row[f"r1@{eps:g}"] for row in rows])
        r2 = np.mean([row[f"r2@{eps:g}"] for row in rows])
        frozen = np.mean([row[f"r1@{eps:g}"] * static_share(taskset.task(row["task_id"]), eps) for row in rows])
        ratio = f"{r2 / frozen:.2f}" if frozen > 0 else "--"
        print(f"| {path.stem} | ({', '.join(rows[0]['group'])}) | {r1:.3f} | {r2:.3f} | {frozen:.3f} | {ratio} |")


if __name__ == "__main__":
    main()
