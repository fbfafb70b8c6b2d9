"""The r2 a policy scores without tracking: both objects held still at x̂_0 from the stage switch on.

A teacher that meets stage 1 and then freezes scores, per task, the share of tracked indices whose targets both lie
within ε of x̂_0 (times its r1). Read a teacher's r2 / r1 against this bound: near it, the teacher holds the objects at
x̂_0 and does not follow the path; above it, it tracks. Prints per group (Train tasks, unweighted mean over tasks)
at every ε, and the mean over groups.

Usage: .venv/bin/python benchmarks/static_bound.py TASKSET [--split train] [--eps 0.05 0.075 0.1]
"""

from __future__ import annotations

import argparse
from collections import defaultdict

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
    args = parser.parse_args()
    shares: dict[tuple, list[list[float]]] = defaultdict(list)
    for task in TaskSet.load(args.taskset).select(split=args.split):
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


if __name__ == "__main__":
    main()
