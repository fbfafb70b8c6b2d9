"""One report cell: mean, 95 % bootstrap interval, sd over seeds and the episode count behind it.

A cell averages the way the paper's tables do: a sub-task (group) value is the mean over that group's tasks of
one split (each task: the mean over its evaluation episodes); the cell is the unweighted mean over the groups
that have tasks in the split. Several evaluations of one unit (same policy, algo, ablation, teacher algo, K,
action mode and groups: seeds of one run) enter a group's value as the mean over seeds of their task means.

- interval: `bootstrap.interval` over the same weighted sum; None when some task lacks per-episode values
  (evaluations written before they were stored).
- sd over seeds: when every unit in the cell has the same number S ≥ 2 of seeds, the cell is recomputed from
  each unit's i-th seed (ordered by the run's seed, then input order), i = 1..S, and sd (ddof 1) is over those
  S values; with unequal seed counts there is no sd (the mean still pools every seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bidexhd.report import bootstrap
from bidexhd.report.rows import groups_of
from bidexhd.report.runs import Evaluation, Group, TaskResult

Members = dict[Group, list[tuple[Evaluation, list[TaskResult]]]]


@dataclass(frozen=True)
class Estimate:
    mean: float
    interval: tuple[float, float] | None
    sd: float | None
    seeds: tuple[int, int]
    """(fewest, most) seeds of a unit in the cell."""
    episodes: tuple[int, int]
    """(fewest, most) episodes of a task in the cell."""
    tasks: int

    def text(self) -> str:
        """"62.50 ± 4.10 [55.0, 70.0]" in %: mean, sd over seeds where there is one, 95 % interval where known."""
        sd = f" ± {100 * self.sd:.2f}" if self.sd is not None else ""
        ci = f" [{100 * self.interval[0]:.1f}, {100 * self.interval[1]:.1f}]" if self.interval is not None else ""
        return f"{100 * self.mean:.2f}{sd}{ci}"

    def count_text(self) -> str:
        """"16 ep × 7 tasks", "3 seeds × 16 ep × 7 tasks"; no task count for a single task."""
        span = lambda low, high: str(low) if low == high else f"{low}–{high}"  # noqa: E731
        seeds = f"{span(*self.seeds)} seeds × " if self.seeds[1] > 1 else ""
        tasks = f" × {self.tasks} task{'s' if self.tasks != 1 else ''}" if self.tasks != 1 else ""
        return f"{seeds}{span(*self.episodes)} ep{tasks}"


def unit_key(e: Evaluation) -> tuple:
    return e.policy, e.algo, e.ablation, e.teacher_algo, e.k_future, e.mode, e.groups


def estimate(evals: Sequence[Evaluation], split: str, key: str, groups: Sequence[Group] | None = None,
             task_id: str | None = None) -> Estimate | None:
    """The cell of `evals` over `groups` (default: all their groups) in `split`, metric `key` ("r1@0.1");
    `task_id`: that task only. None when no evaluated task of `split` is there."""
    members = _members(evals, split, key, groups or groups_of(evals), task_id)
    if not members:
        return None
    parts = _weights(members)
    replicates = _replicates([e for rows in members.values() for e, _ in rows])
    sd = None
    if replicates:
        values = [sum(w * t.metrics[key] for w, _, t in _weights(_restrict(members, chosen))) for chosen in replicates]
        sd = float(np.std(values, ddof=1))
    with_values = all(key in t.values for _, _, t in parts)
    ci = (bootstrap.interval([(w, f"{e.path}|{split}|{t.task_id}", t.values[key]) for w, e, t in parts])
          if with_values else None)
    counts = [len(v) for v in _units([e for _, e, _ in parts]).values()]
    episodes = [t.episodes for _, _, t in parts]
    return Estimate(mean=sum(w * t.metrics[key] for w, _, t in parts), interval=ci, sd=sd,
                    seeds=(min(counts), max(counts)), episodes=(min(episodes), max(episodes)),
                    tasks=len({t.task_id for _, _, t in parts}))


def _members(evals: Sequence[Evaluation], split: str, key: str, groups: Sequence[Group],
             task_id: str | None) -> Members:
    members: Members = {}
    for g in groups:
        for e in evals:
            rows = [t for t in e.tasks(split, g) if key in t.metrics and (task_id is None or t.task_id == task_id)]
            if rows:
                members.setdefault(g, []).append((e, rows))
    return members


def _weights(members: Members) -> list[tuple[float, Evaluation, TaskResult]]:
    """(weight, evaluation, task) so that the cell is sum(weight · task mean): groups, then seeds, then tasks."""
    return [(1 / len(members) / len(rows) / len(tasks), e, t)
            for rows in members.values() for e, tasks in rows for t in tasks]


def _restrict(members: Members, chosen: set[int]) -> Members:
    kept = {g: [(e, tasks) for e, tasks in rows if id(e) in chosen] for g, rows in members.items()}
    return {g: rows for g, rows in kept.items() if rows}


def _units(evals: Sequence[Evaluation]) -> dict[tuple, list[Evaluation]]:
    """Unit → its evaluations (each once), ordered by seed (unknown last), then input order."""
    units: dict[tuple, list[Evaluation]] = {}
    for e in evals:
        seeds = units.setdefault(unit_key(e), [])
        if all(e is not other for other in seeds):
            seeds.append(e)
    return {u: sorted(es, key=lambda e: (e.seed is None, e.seed or 0)) for u, es in units.items()}


def _replicates(evals: Sequence[Evaluation]) -> list[set[int]]:
    """Per seed index i, the ids of every unit's i-th evaluation; [] unless all units have the same S ≥ 2."""
    units = _units(evals)
    counts = {len(es) for es in units.values()}
    if len(counts) != 1 or counts == {1}:
        return []
    return [{id(es[i]) for es in units.values()} for i in range(counts.pop())]
