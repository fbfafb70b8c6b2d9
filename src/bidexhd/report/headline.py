"""The report's first tables: Table 1's rows that ran beside the paper's published numbers, then the baselines."""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.report import paper_numbers as paper
from bidexhd.report.cells import CELL_NOTE, DEFAULT_EPSILON, HEADERS, NO_TASKS, metric_cells
from bidexhd.report.consistency import TaskSetInfo
from bidexhd.report.document import Table
from bidexhd.report.rows import (
    BASELINE_ROWS,
    MODE_SUFFIX,
    PAPER_K,
    RESIDUAL,
    RESIDUAL_FEEDBACK,
    RESIDUAL_GRASPS,
    TABLE1_ROWS,
    RowSpec,
    ran,
    select,
)
from bidexhd.report.runs import ABSOLUTE, Evaluation
from bidexhd.tasks.taskset import SPLITS

AVERAGING = ("Each cell: mean over the row's sub-task groups that have tasks in that split of the group's mean over "
             "its tasks (each task: its evaluation episodes).")
PAPER_BESIDE_OTHER_MODE = f"{paper.LABEL}; absolute actions, the paper has no residual method"
"""Source of the paper row shown beside a row of another action mode (its absolute counterpart's numbers)."""


def ours_label(evals: Sequence[Evaluation], taskset: TaskSetInfo | None) -> str:
    tasks = len({t.task_id for e in evals for split in SPLITS for t in e.splits[split]})
    return f"ours: {taskset.label if taskset else 'task set not named'}, {tasks} task{'s' if tasks != 1 else ''}"


def _rows(evals: Sequence[Evaluation], specs: Sequence[RowSpec], taskset: TaskSetInfo | None,
          epsilon: float) -> list[list[str]]:
    rows = []
    for spec in ran(evals, specs):
        chosen = select(evals, spec)
        rows.append([spec.name, ours_label(chosen, taskset), *metric_cells(chosen, epsilon)])
        if spec.paper in paper.TABLE1 and epsilon == DEFAULT_EPSILON:
            label = paper.LABEL if spec.mode == ABSOLUTE else PAPER_BESIDE_OTHER_MODE
            rows.append([spec.paper, label, *paper.cells(paper.TABLE1[spec.paper])])
    return rows


def headline_table(evals: Sequence[Evaluation], taskset: TaskSetInfo | None,
                   epsilon: float = DEFAULT_EPSILON) -> Table | None:
    """Our Table 1 rows that ran, each followed by the paper's row; None if none ran."""
    ran_modes = {spec.mode for spec in ran(evals, TABLE1_ROWS)}
    modes = (f"Rows named '…{MODE_SUFFIX[RESIDUAL]}': policies acting in the residual action mode (joint target = "
             "retargeted human reference + residual; students and BC: trained in that mode's env, e.g. distilled "
             "from such teachers), not in the paper; the paper row beside one is the paper's method of the same "
             "name, in absolute mode. ") if ran_modes & {RESIDUAL, RESIDUAL_GRASPS, RESIDUAL_FEEDBACK} else ""
    if RESIDUAL_GRASPS in ran_modes:
        modes += (f"'…{MODE_SUFFIX[RESIDUAL_GRASPS]}': the same around a reference whose grasps a physical search "
                  "chose (sim/grasp_search.py). ")
    if RESIDUAL_FEEDBACK in ran_modes:
        modes += (f"'…{MODE_SUFFIX[RESIDUAL_FEEDBACK]}': the same with the wrists corrected along each object's "
                  "position error (sim/object_feedback.py). ")
    return _table(_rows(evals, TABLE1_ROWS, taskset, epsilon), "table1",
                  f"Table 1: r1 / r2 per split, ε_succ = ε_track = {epsilon:g}, ours beside the paper",
                  f"{AVERAGING} +DAgger rows: students with K = {PAPER_K}. Rows labelled '{paper.LABEL}' are the "
                  f"paper's published numbers ({paper.TABLE1_SOURCE}; its task counts per split from "
                  f"{paper.TASKS_SOURCE}), on another task suite and budget than ours. {modes}"
                  f"'{NO_TASKS}': no task of that split.")


def baseline_table(evals: Sequence[Evaluation], taskset: TaskSetInfo | None,
                   epsilon: float = DEFAULT_EPSILON) -> Table | None:
    """The hold-still and replay baselines that were given; None if neither was."""
    return _table(_rows(evals, BASELINE_ROWS, taskset, epsilon), "baselines",
                  f"Baselines that learn nothing, ε = {epsilon:g}",
                  "Hold-still: zero delta actions; replay: zero residual actions on the retargeted human motion "
                  "(searched grasps: with the grasps a physical search chose, sim/grasp_search.py). "
                  f"What r1 / r2 the tasks give away for free. {AVERAGING}")


def _table(rows: list[list[str]], key: str, title: str, caption: str) -> Table | None:
    return Table(key, title, f"{caption} {CELL_NOTE}", ["Method", "Source", *HEADERS], rows) if rows else None
