"""The paper's tables from evaluation records: Table 1, per-sub-task (teachers), per-category (students, BC), ε, K.

Baseline evaluations (`bidexhd evaluate --baseline`) add rows "hold-still baseline" and "replay baseline (zero
residual)" to Table 1 and a per-sub-task table each, only when such an evaluation is given, so a report without
them is unchanged. Given a hold-still evaluation, the per-sub-task tables also count, per group, the tasks whose
stage 1 holding still already meets (hold r1 at ε = 0.1 above 0), and `hold_flag_table` lists those tasks.

Every number is an average of per-task values, built the way the paper builds its tables: a sub-task
(group) value is the unweighted mean over that group's tasks of one split (the evaluation JSON's per-task
rows, each the mean over its episodes); every aggregate above it (a category row, an "Average" row, a Table 1
cell) is the unweighted mean over the group values of the groups that have tasks in that split. This
reproduces the paper's own averages: the 16 sub-task rows of its BiDexHD-PPO appendix table average to its
Table 1 Train r1 of 90.55, and the category rows of BiDexHD-IPPO+DAgger, weighted by their sub-task counts,
to its 99.38. Several evaluations of one row (seeds) pool their task rows. A row nobody ran says "not run"; a
split without tasks says "--", as in the paper.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from bidexhd.report.runs import Evaluation, Group, Run
from bidexhd.tasks.taskset import SPLITS

NOT_RUN = "not run"
NO_TASKS = "--"
DEFAULT_EPSILON = 0.1
EPSILONS = (0.05, 0.075, 0.1)
K_VALUES = (0, 1, 2, 5)
PAPER_K = 5
SPLIT_NAMES = {"train": "Train", "test_comb": "Test Comb", "test_new": "Test New"}
COLUMNS = [(split, metric) for split in SPLITS for metric in ("r1", "r2")]
METRIC_HEADERS = [f"{SPLIT_NAMES[split]} {metric} (%)" for split, metric in COLUMNS]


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
"""The paper's rows, always shown ("not run" without an evaluation)."""
HOLD = RowSpec("hold-still baseline", lambda e: e.policy == "baseline" and e.algo == "hold")
BASELINE_ROWS = (HOLD, RowSpec("replay baseline (zero residual)",
                               lambda e: e.policy == "baseline" and e.algo == "replay"))
"""Shown beside the paper's rows only when an evaluation of them is given."""
FLAG_EPSILON = 0.1
FLAG_HEADER = f"Stage 1 met holding still (tasks, r1@{FLAG_EPSILON:g} > 0)"


@dataclass
class Table:
    key: str
    """Anchor / file stem, e.g. "table1"."""
    title: str
    caption: str
    """What every cell averages."""
    headers: list[str]
    rows: list[list[str]]


def evaluations(runs: Sequence[Run]) -> list[Evaluation]:
    return [r.evaluation for r in runs if r.evaluation is not None]


def select(evals: Sequence[Evaluation], spec: RowSpec) -> list[Evaluation]:
    return [e for e in evals if spec.matches(e)]


def given_baselines(evals: Sequence[Evaluation]) -> list[RowSpec]:
    return [spec for spec in BASELINE_ROWS if select(evals, spec)]


def unmatched(evals: Sequence[Evaluation]) -> list[Evaluation]:
    """Evaluations no table takes: MAPPO teachers, PPO-distilled students with K ≠ 5 (IPPO-distilled ones of any
    K are in the K table)."""
    k_table = [RowSpec(f"K={k}", _student("ippo", k)) for k in K_VALUES]
    return [e for e in evals if not any(spec.matches(e) for spec in (*TABLE1_ROWS, *BASELINE_ROWS, *k_table))]


def group_value(evals: Sequence[Evaluation], group: Group, split: str, key: str) -> float | None:
    values = [t.metrics[key] for e in evals for t in e.tasks(split, group) if key in t.metrics]
    return sum(values) / len(values) if values else None


def groups_of(evals: Sequence[Evaluation]) -> list[Group]:
    return sorted({g for e in evals for g in e.groups})


def average(evals: Sequence[Evaluation], split: str, key: str, groups: Sequence[Group] | None = None) -> float | None:
    values = [v for g in (groups or groups_of(evals)) if (v := group_value(evals, g, split, key)) is not None]
    return sum(values) / len(values) if values else None


def cell(value: float | None) -> str:
    return NO_TASKS if value is None else f"{100 * value:.2f}"


def metric_cells(evals: Sequence[Evaluation], epsilon: float, groups: Sequence[Group] | None = None) -> list[str]:
    if not evals:
        return [NOT_RUN] * len(COLUMNS)
    return [cell(average(evals, split, f"{metric}@{epsilon:g}", groups)) for split, metric in COLUMNS]


def table1(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON) -> Table:
    specs = (*TABLE1_ROWS, *given_baselines(evals))
    rows = [[spec.name, *metric_cells(select(evals, spec), epsilon)] for spec in specs]
    baselines = (" Baseline rows (policies that learn nothing; hold-still: zero delta actions, replay: zero residual "
                 "actions on the retargeted human motion) average over the groups they were evaluated on."
                 if len(specs) > len(TABLE1_ROWS) else "")
    return Table("table1", f"Table 1: r1 / r2 per split, ε_succ = ε_track = {epsilon:g}",
                 f"Each cell: mean over the row's sub-task groups that have tasks in that split of the group's mean "
                 f"over its tasks (each task: its evaluation episodes). +DAgger rows: students with K = {PAPER_K}. "
                 f"'{NOT_RUN}': no evaluation of that row was given; '{NO_TASKS}': no task of that split.{baselines}",
                 ["Method", *METRIC_HEADERS], rows)


def subtask_tables(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON) -> list[Table]:
    """One table per teacher row, then per given baseline row, over every group any teacher or baseline was
    evaluated on (appendix C.1 layout); given a hold-still evaluation, a last column counts each group's tasks
    whose stage 1 holding still meets."""
    candidates = [e for e in evals if e.policy in ("teacher", "baseline")]
    groups = groups_of(candidates)
    holds = select(evals, HOLD)
    flags = hold_flags(evals)
    flag = (lambda gs: [_flag_cell(holds, flags, gs)]) if holds else (lambda gs: [])
    headers = ["Action", "Sub-task", *METRIC_HEADERS, *([FLAG_HEADER] if holds else [])]
    caption = ("Sub-task rows: mean over the group's tasks of that split. Average: mean over the sub-task rows that "
               "have tasks in that split.")
    if holds:
        caption += (f" Last column: of the hold-still baseline's tasks of the group (every split; Average: of all "
                    f"groups), how many reach stage 1 in some episode without moving (r1@{FLAG_EPSILON:g} > 0).")
    tables = []
    for spec in (*TEACHER_ROWS, *given_baselines(evals)):
        chosen = select(candidates, spec)
        rows = [[g[0], f"({', '.join(g)})", *(metric_cells(chosen, epsilon, [g]) if g in groups_of(chosen)
                                              else [NOT_RUN] * len(COLUMNS)), *flag([g])] for g in groups]
        rows.append(["Average", "--", *metric_cells(chosen, epsilon), *flag(groups)])
        tables.append(Table(f"subtask-{_slug(spec.name)}", f"{spec.name} per sub-task, ε = {epsilon:g}", caption,
                            headers, rows))
    return tables


def hold_flags(evals: Sequence[Evaluation]) -> list[tuple[Group, str, str, float]]:
    """(group, split, task id, hold r1@0.1) of every task whose stage 1 the hold-still baseline meets in some
    episode (its r1@0.1 above 0; several hold evaluations pool their rows of a task)."""
    values: dict[tuple[Group, str, str], list[float]] = {}
    key = f"r1@{FLAG_EPSILON:g}"
    for e in select(evals, HOLD):
        for split in SPLITS:
            for t in e.splits[split]:
                if key in t.metrics:
                    values.setdefault((t.group, split, t.task_id), []).append(t.metrics[key])
    return [(*where, sum(v) / len(v)) for where, v in values.items() if sum(v) > 0]


def hold_flag_table(evals: Sequence[Evaluation]) -> Table | None:
    """The tasks `hold_flags` finds; None without a hold-still evaluation."""
    if not select(evals, HOLD):
        return None
    rows = [[f"({', '.join(g)})", SPLIT_NAMES[split], task_id, f"{100 * value:.2f}"]
            for g, split, task_id, value in sorted(hold_flags(evals), key=lambda f: (f[0], SPLITS.index(f[1]), f[2]))]
    return Table("hold-stage1", f"Tasks whose stage 1 the hold-still baseline meets (r1@{FLAG_EPSILON:g} > 0)",
                 "Zero delta actions from the task's initial state: the hands never move, yet both objects stay "
                 "within ε of their stage-1 reference for u steps in some episodes, so r1 on these tasks is partly "
                 "free.", ["Sub-task", "Split", "Task", f"hold r1@{FLAG_EPSILON:g} (%)"],
                 rows or [["--", "--", "none: holding still meets stage 1 on no task", "--"]])


def _flag_cell(holds: Sequence[Evaluation], flags: list[tuple[Group, str, str, float]],
               groups: Sequence[Group]) -> str:
    """"flagged / evaluated" tasks of `groups` in the hold-still evaluations; "not run" if none was evaluated."""
    evaluated = {(split, t.task_id) for e in holds for g in groups for split in SPLITS for t in e.tasks(split, g)}
    if not evaluated:
        return NOT_RUN
    return f"{sum(1 for f in flags if f[0] in groups)} / {len(evaluated)}"


def category_table(evals: Sequence[Evaluation], name: str, epsilon: float) -> Table:
    categories = sorted({g[0] for g in groups_of(evals)})
    rows = []
    for category in categories:
        groups = [g for g in groups_of(evals) if g[0] == category]
        rows.append([f"{category} ({len(groups)})", *metric_cells(evals, epsilon, groups)])
    rows.append(["Average", *metric_cells(evals, epsilon)])
    return Table(f"category-{_slug(name)}-eps{epsilon:g}", f"{name} per category, ε = {epsilon:g}",
                 "Category (n sub-tasks): mean over its sub-tasks' values (each the mean over the group's tasks of "
                 "that split). Average: mean over all sub-tasks of all categories, as in the paper.",
                 ["Action", *METRIC_HEADERS], rows)


def category_tables(evals: Sequence[Evaluation]) -> list[Table]:
    """Per-category tables of BC and both +DAgger rows at ε = 0.1, and of BiDexHD-IPPO+DAgger at every ε."""
    tables = []
    for spec in STUDENT_ROWS:
        chosen = select(evals, spec)
        epsilons = sorted(EPSILONS, reverse=True) if spec.name == "BiDexHD-IPPO+DAgger" else [DEFAULT_EPSILON]
        tables += [category_table(chosen, spec.name, eps) for eps in epsilons]  # not run: one "not run" row
    return tables


def epsilon_table(evals: Sequence[Evaluation]) -> Table:
    chosen = select(evals, STUDENT_ROWS[2])
    columns = [metric_cells(chosen, eps) for eps in EPSILONS]
    return Table("epsilon", "Sensitivity of BiDexHD-IPPO+DAgger (K = 5) to ε = ε_succ = ε_track",
                 "Each cell as in Table 1, recomputed at that ε.", ["Metric (%)", *(f"ε = {e:g}" for e in EPSILONS)],
                 _transpose(columns))


def k_table(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON) -> Table:
    columns = [metric_cells(select(evals, RowSpec(f"K={k}", _student("ippo", k))), epsilon) for k in K_VALUES]
    return Table("k-future", f"BiDexHD-IPPO+DAgger with K future steps, ε = {epsilon:g}",
                 "Each cell as in Table 1, for the IPPO-distilled students of that K.",
                 ["Metric (%)", *(f"K = {k}" for k in K_VALUES)], _transpose(columns))


def _transpose(columns: list[list[str]]) -> list[list[str]]:
    return [[header, *(column[i] for column in columns)] for i, header in enumerate(METRIC_HEADERS)]


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-").replace("--", "-")
