"""One row per evaluated task: split, start→reference distance, the hold-still flag, r1 / r2 of every row that ran."""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.report.cells import DEFAULT_EPSILON, NO_TASKS, SPLIT_NAMES
from bidexhd.report.consistency import TaskSetInfo
from bidexhd.report.document import Table
from bidexhd.report.estimate import estimate
from bidexhd.report.hold import FLAG_KEY, hold_values
from bidexhd.report.rows import BASELINE_ROWS, TABLE1_ROWS, ran, select
from bidexhd.report.runs import Evaluation, Group
from bidexhd.report.start_distance import start_distances
from bidexhd.tasks.taskset import SPLITS


def per_task_table(evals: Sequence[Evaluation], taskset: TaskSetInfo | None,
                   epsilon: float = DEFAULT_EPSILON) -> Table | None:
    specs = ran(evals, (*TABLE1_ROWS, *BASELINE_ROWS))
    tasks = _tasks([e for spec in specs for e in select(evals, spec)])
    if not specs or not tasks:
        return None
    distances, distance_note = start_distances(taskset)
    holds = hold_values(evals) if any(spec is BASELINE_ROWS[0] for spec in specs) else None
    headers = ["Task", "Sub-task", "Split", "Start→ref. left / right (cm)",
               *(["Hold meets stage 1"] if holds is not None else [])]
    columns, counts = [], []
    for spec in specs:
        chosen = select(evals, spec)
        cells = {(task_id, metric): estimate(chosen, split, f"{metric}@{epsilon:g}", [group], task_id)
                 for task_id, group, split in tasks for metric in ("r1", "r2")}
        texts = sorted({c.count_text() for c in cells.values() if c})
        shared = len(texts) == 1
        counts.append(f"{spec.name} {texts[0]}" if shared else f"{spec.name} varies (n in its cells)")
        columns.append({k: NO_TASKS if c is None else c.text() + ("" if shared else f" (n = {c.count_text()})")
                        for k, c in cells.items()})
        headers += [f"{spec.name} r1 (%)", f"{spec.name} r2 (%)"]
    rows = []
    for task_id, group, split in tasks:
        hold = [_hold_cell(holds.get(task_id))] if holds is not None else []
        rows.append([task_id, f"({', '.join(group)})", SPLIT_NAMES[split], _distance(distances.get(task_id)), *hold,
                     *(column[(task_id, metric)] for column in columns for metric in ("r1", "r2"))])
    hold_note = (f" Hold meets stage 1: the hold-still baseline's {FLAG_KEY} on the task is above 0 (its value)."
                 if holds is not None else "")
    return Table("per-task", f"Every evaluated task, ε = {epsilon:g}",
                 f"Cells: the row's mean over the task's episodes [95 % bootstrap interval over them]; '{NO_TASKS}': "
                 f"the row did not evaluate the task. n per task: {'; '.join(counts)}. {distance_note}.{hold_note}",
                 headers, rows)


def _tasks(evals: Sequence[Evaluation]) -> list[tuple[str, Group, str]]:
    """(task id, group, split) of every evaluated task, by group, split, task id."""
    found = {t.task_id: (t.task_id, t.group, split) for e in evals for split in SPLITS for t in e.splits[split]}
    return sorted(found.values(), key=lambda t: (t[1], SPLITS.index(t[2]), t[0]))


def _distance(sides: dict[str, float] | None) -> str:
    return NO_TASKS if not sides else f"{100 * sides['left']:.1f} / {100 * sides['right']:.1f}"


def _hold_cell(value: float | None) -> str:
    if value is None:
        return NO_TASKS
    return f"yes ({100 * value:.0f} %)" if value > 0 else "no"
