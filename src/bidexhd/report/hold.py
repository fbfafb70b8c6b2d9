"""Tasks whose stage 1 the hold-still baseline meets: the hands never move, yet r1@0.1 > 0 in some episode."""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.report.cells import NOT_RUN, SPLIT_NAMES
from bidexhd.report.document import Table
from bidexhd.report.rows import HOLD, select
from bidexhd.report.runs import Evaluation, Group
from bidexhd.tasks.taskset import SPLITS

FLAG_EPSILON = 0.1
FLAG_KEY = f"r1@{FLAG_EPSILON:g}"
FLAG_HEADER = f"Stage 1 met holding still (tasks, r1@{FLAG_EPSILON:g} > 0)"
Flag = tuple[Group, str, str, float]
"""(group, split, task id, hold r1@0.1)."""


def hold_values(evals: Sequence[Evaluation]) -> dict[str, float]:
    """Task id → hold-still r1@0.1 (several hold evaluations of a task: their mean)."""
    values: dict[str, list[float]] = {}
    for e in select(evals, HOLD):
        for split in SPLITS:
            for t in e.splits[split]:
                if FLAG_KEY in t.metrics:
                    values.setdefault(t.task_id, []).append(t.metrics[FLAG_KEY])
    return {task_id: sum(v) / len(v) for task_id, v in values.items()}


def hold_flags(evals: Sequence[Evaluation]) -> list[Flag]:
    """Every task whose stage 1 the hold-still baseline meets in some episode, sorted by group, split, task."""
    values, flags = hold_values(evals), {}
    for e in select(evals, HOLD):
        for split in SPLITS:
            for t in e.splits[split]:
                if values.get(t.task_id, 0) > 0:
                    flags[t.task_id] = (t.group, split, t.task_id, values[t.task_id])
    return sorted(flags.values(), key=lambda f: (f[0], SPLITS.index(f[1]), f[2]))


def hold_flag_table(evals: Sequence[Evaluation]) -> Table | None:
    """The tasks `hold_flags` finds; None without a hold-still evaluation."""
    if not select(evals, HOLD):
        return None
    rows = [[f"({', '.join(g)})", SPLIT_NAMES[split], task_id, f"{100 * value:.2f}"]
            for g, split, task_id, value in hold_flags(evals)]
    episodes = sorted({t.episodes for e in select(evals, HOLD) for split in SPLITS for t in e.splits[split]})
    return Table("hold-stage1", f"Tasks whose stage 1 the hold-still baseline meets (r1@{FLAG_EPSILON:g} > 0)",
                 "Zero delta actions from the task's initial state: the hands never move, yet both objects stay "
                 "within ε of their stage-1 reference for u steps in some episodes, so r1 on these tasks is partly "
                 f"free. n = {' or '.join(map(str, episodes))} episodes per task (several hold evaluations of a task: "
                 "the mean of theirs).", ["Sub-task", "Split", "Task", f"hold r1@{FLAG_EPSILON:g} (%)"],
                 rows or [["--", "--", "none: holding still meets stage 1 on no task", "--"]])


def flag_cell(evals: Sequence[Evaluation], groups: Sequence[Group]) -> str:
    """"flagged / evaluated" tasks of `groups` in the hold-still evaluations; "not run" if none was evaluated."""
    holds = select(evals, HOLD)
    evaluated = {t.task_id for e in holds for g in groups for split in SPLITS for t in e.tasks(split, g)}
    if not evaluated:
        return NOT_RUN
    return f"{sum(1 for f in hold_flags(evals) if f[0] in groups)} / {len(evaluated)}"
