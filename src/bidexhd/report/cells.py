"""The r1 / r2 columns of every split and their episode counts, as table cells (text)."""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.report.estimate import estimate
from bidexhd.report.runs import Evaluation, Group
from bidexhd.tasks.taskset import SPLITS

NOT_RUN = "not run"
NO_TASKS = "--"
DEFAULT_EPSILON = 0.1
EPSILONS = (0.05, 0.075, 0.1)
SPLIT_NAMES = {"train": "Train", "test_comb": "Test Comb", "test_new": "Test New"}
COLUMNS = [(split, metric) for split in SPLITS for metric in ("r1", "r2")]
METRIC_HEADERS = [f"{SPLIT_NAMES[split]} {metric} (%)" for split, metric in COLUMNS]
COUNT_HEADERS = [f"{SPLIT_NAMES[split]} n" for split in SPLITS]
HEADERS = [*METRIC_HEADERS, *COUNT_HEADERS]
"""r1 and r2 of each split, then each split's episode count (r1 and r2 of a split share their episodes)."""
CELL_NOTE = ("Cell: mean [95 % interval: bootstrap over episodes within tasks, 2000 resamples]; \"± sd\" over seeds "
             "where a row has several; n: seeds × episodes per task × tasks.")


def metric_cells(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON,
                 groups: Sequence[Group] | None = None) -> list[str]:
    """HEADERS' cells of `evals` over `groups` ("--" for a split without tasks)."""
    values, counts = [], []
    for split in SPLITS:
        cells = [estimate(evals, split, f"{metric}@{epsilon:g}", groups) for metric in ("r1", "r2")]
        values += [c.text() if c else NO_TASKS for c in cells]
        counts.append(cells[0].count_text() if cells[0] else NO_TASKS)
    return [*values, *counts]


def missing_intervals(evals: Sequence[Evaluation]) -> list[Evaluation]:
    """Evaluations with some task lacking per-episode values (their cells have no interval)."""
    return [e for e in evals if any(not t.values for split in SPLITS for t in e.splits[split])]
