"""The paper's appendix tables from evaluation records: per sub-task (teachers, baselines), per category (students,
BC), the ε and K tables; only for rows that ran (`rows.ran`).

Every cell is an `estimate.Estimate` (mean over the groups' per-task means, 95 % bootstrap interval, sd over
seeds), built the way the paper builds its tables: a sub-task (group) value is the unweighted mean over that
group's tasks of one split; every aggregate above it (a category row, an "Average" row, a Table 1 cell) is the
unweighted mean over the groups that have tasks in that split. This reproduces the paper's own averages: the 16
sub-task rows of its BiDexHD-PPO appendix table average to its Table 1 Train r1 of 90.55, and the category rows of
BiDexHD-IPPO+DAgger, weighted by their sub-task counts, to its 99.38. A split without tasks says "--".
"""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.report import paper_numbers as paper
from bidexhd.report import rows as row_specs
from bidexhd.report.cells import CELL_NOTE, DEFAULT_EPSILON, EPSILONS, HEADERS, metric_cells
from bidexhd.report.document import Table
from bidexhd.report.hold import FLAG_EPSILON, FLAG_HEADER, flag_cell
from bidexhd.report.rows import groups_of, ran, select
from bidexhd.report.runs import ABSOLUTE, Evaluation


def subtask_tables(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON) -> list[Table]:
    """One table per teacher and baseline row that ran, over the groups it was evaluated on (appendix C.1
    layout); given a hold-still evaluation, a last column counts each group's tasks whose stage 1 holding still
    meets."""
    holds = bool(select(evals, row_specs.HOLD))
    flag = (lambda gs: [flag_cell(evals, gs)]) if holds else (lambda gs: [])
    caption = ("Sub-task rows: mean over the group's tasks of that split. Average: mean over the sub-task rows that "
               f"have tasks in that split. {CELL_NOTE}")
    if holds:
        caption += (f" Last column: of the hold-still baseline's tasks of the group (every split; Average: of all "
                    f"groups), how many reach stage 1 in some episode without moving (r1@{FLAG_EPSILON:g} > 0).")
    tables = []
    for spec in ran(evals, (*row_specs.TEACHER_ROWS, *row_specs.BASELINE_ROWS)):
        chosen = select(evals, spec)
        groups = groups_of(chosen)
        rows = [[g[0], f"({', '.join(g)})", *metric_cells(chosen, epsilon, [g]), *flag([g])] for g in groups]
        rows.append(["Average", "--", *metric_cells(chosen, epsilon), *flag(groups)])
        tables.append(Table(f"subtask-{slug(spec.name)}", f"{spec.name} per sub-task, ε = {epsilon:g}", caption,
                            ["Action", "Sub-task", *HEADERS, *([FLAG_HEADER] if holds else [])], rows))
    return tables


def category_table(evals: Sequence[Evaluation], name: str, epsilon: float) -> Table:
    categories = sorted({g[0] for g in groups_of(evals)})
    rows = []
    for category in categories:
        groups = [g for g in groups_of(evals) if g[0] == category]
        rows.append([f"{category} ({len(groups)})", *metric_cells(evals, epsilon, groups)])
    rows.append(["Average", *metric_cells(evals, epsilon)])
    return Table(f"category-{slug(name)}-eps{epsilon:g}", f"{name} per category, ε = {epsilon:g}",
                 "Category (n sub-tasks): mean over its sub-tasks' values (each the mean over the group's tasks of "
                 f"that split). Average: mean over all sub-tasks of all categories, as in the paper. {CELL_NOTE}",
                 ["Action", *HEADERS], rows)


def category_tables(evals: Sequence[Evaluation]) -> list[Table]:
    """Per-category tables of the student rows that ran at ε = 0.1, and of BiDexHD-IPPO+DAgger at every ε."""
    tables = []
    for spec in ran(evals, row_specs.STUDENT_ROWS):
        chosen = select(evals, spec)
        epsilons = _epsilons(chosen) if spec in row_specs.IPPO_DAGGER.values() else [DEFAULT_EPSILON]
        tables += [category_table(chosen, spec.name, eps) for eps in sorted(epsilons, reverse=True)]
    return tables


def epsilon_table(evals: Sequence[Evaluation], mode: str = ABSOLUTE) -> Table | None:
    """BiDexHD-IPPO+DAgger (K = 5) of action mode `mode` at each ε, beside the paper's; None if it did not run."""
    spec = row_specs.IPPO_DAGGER[mode]
    chosen = select(evals, spec)
    if not chosen:
        return None
    epsilons = _epsilons(chosen)
    columns = [c for eps in epsilons for c in (metric_cells(chosen, eps), paper.cells(paper.EPSILON[eps]))]
    headers = [h for eps in epsilons for h in (f"ε = {eps:g}", f"ε = {eps:g} ({paper.LABEL})")]
    return Table(_mode_key("epsilon", mode), f"Sensitivity of {spec.name} (K = 5) to ε = ε_succ = ε_track",
                 f"Each cell as in Table 1, recomputed at that ε; paper columns: {paper.EPSILON_SOURCE}"
                 f"{_paper_mode_note(mode)}. {CELL_NOTE}", ["Metric", *headers], transpose(columns))


def k_table(evals: Sequence[Evaluation], epsilon: float = DEFAULT_EPSILON, mode: str = ABSOLUTE) -> Table | None:
    """BiDexHD-IPPO+DAgger students (action mode `mode`) of each K that ran, beside the paper's; None if none ran."""
    columns_of_mode = row_specs.K_ROWS[mode]
    specs = ran(evals, columns_of_mode)
    if not specs:
        return None
    ks = [row_specs.K_VALUES[columns_of_mode.index(spec)] for spec in specs]
    columns = [c for k, spec in zip(ks, specs, strict=True)
               for c in (metric_cells(select(evals, spec), epsilon), paper.cells(paper.K[k]))]
    headers = [h for k in ks for h in (f"K = {k}", f"K = {k} ({paper.LABEL})")]
    return Table(_mode_key("k-future", mode), f"{row_specs.IPPO_DAGGER[mode].name} with K future steps, "
                 f"ε = {epsilon:g}", f"Each cell as in Table 1, for the IPPO-distilled students of that K; paper "
                 f"columns: {paper.K_SOURCE}{_paper_mode_note(mode)}. {CELL_NOTE}", ["Metric", *headers],
                 transpose(columns))


def _mode_key(key: str, mode: str) -> str:
    return key if mode == ABSOLUTE else f"{key}-{mode}"


def _paper_mode_note(mode: str) -> str:
    return "" if mode == ABSOLUTE else " (absolute actions: the paper has no residual method)"


def _epsilons(evals: Sequence[Evaluation]) -> list[float]:
    """The paper's ε values every one of `evals` was evaluated at."""
    return [eps for eps in EPSILONS if all(any(abs(eps - t) < 1e-9 for t in e.thresholds) for e in evals)]


def transpose(columns: list[list[str]]) -> list[list[str]]:
    return [[header, *(column[i] for column in columns)] for i, header in enumerate(HEADERS)]


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-").replace("--", "-")
