"""The report's rows: which evaluations make the paper's Table 1 rows, the baseline rows and the K table's columns.

A row that no given evaluation matches is not run: the report leaves it out and lists it in one line.

The action mode is part of a row's identity (`Evaluation.mode`: the paper's "absolute" joint targets, or
"residual": the retargeted human reference plus a residual). Every teacher, student and BC row of the paper has a
residual twin, named "<paper row>, residual (ours: demo-guided)" and placed right after it; the paper has no
residual method, so the paper row shown beside a twin is its absolute counterpart's. Evaluations of another mode
("delta") match no row.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from bidexhd.report.runs import ABSOLUTE, Evaluation, Group, Run

K_VALUES = (0, 1, 2, 5)
PAPER_K = 5
RESIDUAL = "residual"
RESIDUAL_GRASPS = "residual+grasps"
"""Residual mode around a reference whose grasps the physical search chose (EnvConfig.reference.grasp_search)."""
RESIDUAL_FEEDBACK = "residual+grasps+feedback"
"""The same with the object feedback on the wrists (EnvConfig.object_feedback)."""
MODES = (ABSOLUTE, RESIDUAL, RESIDUAL_GRASPS, RESIDUAL_FEEDBACK)
"""The action modes that have rows: the paper's first."""
MODE_SUFFIX = {ABSOLUTE: "", RESIDUAL: ", residual (ours: demo-guided)",
               RESIDUAL_GRASPS: ", residual, searched grasps (ours: demo-guided)",
               RESIDUAL_FEEDBACK: ", residual, searched grasps, object feedback (ours: demo-guided)"}


@dataclass(frozen=True)
class RowSpec:
    name: str
    matches: Callable[[Evaluation], bool]
    paper: str | None = None
    """The paper's row (`paper_numbers.TABLE1` key) shown beside this one; None: none."""
    mode: str | None = None
    """The action mode of the evaluations it takes; None: any (the baselines, whose modes are fixed)."""


def _teacher(algo: str, ablation: str, mode: str) -> Callable[[Evaluation], bool]:
    return lambda e: e.policy == "teacher" and e.algo == algo and e.ablation == ablation and e.mode == mode


def _student(teacher_algo: str, mode: str, k: int | None = PAPER_K) -> Callable[[Evaluation], bool]:
    return lambda e: (e.policy == "student" and e.teacher_algo == teacher_algo and e.mode == mode
                      and (k is None or e.k_future == k))


def _row(paper: str, matches: Callable[[str], Callable[[Evaluation], bool]], mode: str) -> RowSpec:
    return RowSpec(paper + MODE_SUFFIX[mode], matches(mode), paper, mode)


def _both_modes(rows: Sequence[tuple[str, Callable[[str], Callable[[Evaluation], bool]]]]) -> tuple[RowSpec, ...]:
    """Each paper row, then its residual twin."""
    return tuple(_row(paper, matches, mode) for paper, matches in rows for mode in MODES)


TEACHER_ROWS = _both_modes([
    ("BiDexHD-PPO", lambda m: _teacher("ppo", "none", m)), ("BiDexHD-IPPO", lambda m: _teacher("ippo", "none", m)),
    ("BiDexHD-IPPO (w/o stage-1)", lambda m: _teacher("ippo", "no-stage1", m)),
    ("BiDexHD-IPPO (w/o gc)", lambda m: _teacher("ippo", "no-gc", m)),
    ("BiDexHD-IPPO (w/o bonus)", lambda m: _teacher("ippo", "no-bonus", m))])
STUDENT_ROWS = _both_modes([
    ("BC", lambda m: lambda e: e.policy == "bc" and e.mode == m),
    ("BiDexHD-PPO+DAgger", lambda m: _student("ppo", m)), ("BiDexHD-IPPO+DAgger", lambda m: _student("ippo", m))])
TABLE1_ROWS = TEACHER_ROWS + STUDENT_ROWS
"""The paper's rows, each followed by its residual twin."""
PAPER_ROWS = tuple(spec for spec in TABLE1_ROWS if spec.mode == ABSOLUTE)
IPPO_DAGGER = {spec.mode: spec for spec in STUDENT_ROWS if spec.paper == "BiDexHD-IPPO+DAgger"}
"""Action mode → its BiDexHD-IPPO+DAgger row (K = 5)."""
HOLD = RowSpec("hold-still baseline", lambda e: e.policy == "baseline" and e.algo == "hold")


def _replay(modes: tuple[str, ...], exclude: bool = False) -> Callable[[Evaluation], bool]:
    return lambda e: e.policy == "baseline" and e.algo == "replay" and (e.mode in modes) != exclude


BASELINE_ROWS = (HOLD, RowSpec("replay baseline (zero residual)", _replay((RESIDUAL_GRASPS, RESIDUAL_FEEDBACK), True)),
                 RowSpec("replay baseline, searched grasps", _replay((RESIDUAL_GRASPS,))),
                 RowSpec("replay baseline, searched grasps, object feedback", _replay((RESIDUAL_FEEDBACK,))))
K_ROWS = {mode: tuple(RowSpec(f"K = {k}", _student("ippo", mode, k), mode=mode) for k in K_VALUES) for mode in MODES}
"""Action mode → the K table's columns: IPPO-distilled students of each K."""


def evaluations(runs: Sequence[Run]) -> list[Evaluation]:
    return [r.evaluation for r in runs if r.evaluation is not None]


def select(evals: Sequence[Evaluation], spec: RowSpec) -> list[Evaluation]:
    return [e for e in evals if spec.matches(e)]


def ran(evals: Sequence[Evaluation], specs: Sequence[RowSpec]) -> list[RowSpec]:
    """The specs some evaluation matches, in order."""
    return [spec for spec in specs if select(evals, spec)]


def not_run(evals: Sequence[Evaluation], specs: Sequence[RowSpec]) -> list[str]:
    return [spec.name for spec in specs if not select(evals, spec)]


def modes_run(evals: Sequence[Evaluation]) -> list[str]:
    """The paper's mode, then every other mode some Table 1 row ran in: the modes whose missing rows are named."""
    ran_modes = {spec.mode for spec in ran(evals, TABLE1_ROWS)}
    return [mode for mode in MODES if mode == ABSOLUTE or mode in ran_modes]


def unmatched(evals: Sequence[Evaluation]) -> list[Evaluation]:
    """Evaluations no table takes: MAPPO teachers, PPO-distilled students with K ≠ 5 (IPPO-distilled ones of any
    K are in a K table), evaluations in another action mode than absolute or residual."""
    specs = (*TABLE1_ROWS, *BASELINE_ROWS, *(spec for columns in K_ROWS.values() for spec in columns))
    return [e for e in evals if not any(spec.matches(e) for spec in specs)]


def groups_of(evals: Sequence[Evaluation]) -> list[Group]:
    return sorted({g for e in evals for g in e.groups})
