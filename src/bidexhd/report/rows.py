"""The report's rows: which evaluations make the paper's Table 1 rows, the baseline rows and the K table's columns.

A row that no given evaluation matches is not run: the report leaves it out and lists it in one line.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from bidexhd.report.runs import Evaluation, Group, Run

K_VALUES = (0, 1, 2, 5)
PAPER_K = 5


@dataclass(frozen=True)
class RowSpec:
    name: str
    matches: Callable[[Evaluation], bool]


def _teacher(algo: str, ablation: str) -> Callable[[Evaluation], bool]:
    return lambda e: e.policy == "teacher" and e.algo == algo and e.ablation == ablation


def _student(teacher_algo: str, k: int | None = PAPER_K) -> Callable[[Evaluation], bool]:
    return lambda e: e.policy == "student" and e.teacher_algo == teacher_algo and (k is None or e.k_future == k)


TEACHER_ROWS = (RowSpec("BiDexHD-PPO", _teacher("ppo", "none")), RowSpec("BiDexHD-IPPO", _teacher("ippo", "none")),
                RowSpec("BiDexHD-IPPO (w/o stage-1)", _teacher("ippo", "no-stage1")),
                RowSpec("BiDexHD-IPPO (w/o gc)", _teacher("ippo", "no-gc")),
                RowSpec("BiDexHD-IPPO (w/o bonus)", _teacher("ippo", "no-bonus")))
STUDENT_ROWS = (RowSpec("BC", lambda e: e.policy == "bc"),
                RowSpec("BiDexHD-PPO+DAgger", _student("ppo")), RowSpec("BiDexHD-IPPO+DAgger", _student("ippo")))
TABLE1_ROWS = TEACHER_ROWS + STUDENT_ROWS
"""The paper's rows."""
IPPO_DAGGER = STUDENT_ROWS[2]
HOLD = RowSpec("hold-still baseline", lambda e: e.policy == "baseline" and e.algo == "hold")
BASELINE_ROWS = (HOLD, RowSpec("replay baseline (zero residual)",
                               lambda e: e.policy == "baseline" and e.algo == "replay"))
K_ROWS = tuple(RowSpec(f"K = {k}", _student("ippo", k)) for k in K_VALUES)
"""The K table's columns: IPPO-distilled students of each K."""


def evaluations(runs: Sequence[Run]) -> list[Evaluation]:
    return [r.evaluation for r in runs if r.evaluation is not None]


def select(evals: Sequence[Evaluation], spec: RowSpec) -> list[Evaluation]:
    return [e for e in evals if spec.matches(e)]


def ran(evals: Sequence[Evaluation], specs: Sequence[RowSpec]) -> list[RowSpec]:
    """The specs some evaluation matches, in order."""
    return [spec for spec in specs if select(evals, spec)]


def not_run(evals: Sequence[Evaluation], specs: Sequence[RowSpec]) -> list[str]:
    return [spec.name for spec in specs if not select(evals, spec)]


def unmatched(evals: Sequence[Evaluation]) -> list[Evaluation]:
    """Evaluations no table takes: MAPPO teachers, PPO-distilled students with K ≠ 5 (IPPO-distilled ones of any
    K are in the K table)."""
    return [e for e in evals if not any(spec.matches(e) for spec in (*TABLE1_ROWS, *BASELINE_ROWS, *K_ROWS))]


def groups_of(evals: Sequence[Evaluation]) -> list[Group]:
    return sorted({g for e in evals for g in e.groups})
