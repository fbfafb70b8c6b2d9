"""Assemble a report from run directories: tables, learning curves, rollouts; write report.md and report.html.

Order: results first (Table 1's rows that ran beside the paper's numbers, the baselines, one line naming what was
not run), then the appendix tables, the per-task table, learning curves, rollouts and the runs table.
Layout of the report folder: report.md (links figures/*.png and media/*.mp4), report.html (the same, with
every image and video embedded, so it is one self-contained file), figures/, media/.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from bidexhd.report import rows, tables
from bidexhd.report.cells import missing_intervals
from bidexhd.report.consistency import TaskSetInfo, check_comparable, shared_taskset
from bidexhd.report.curves import plot_curves
from bidexhd.report.document import Document, Image, Section, Table, Video
from bidexhd.report.headline import baseline_table, headline_table
from bidexhd.report.hold import hold_flag_table
from bidexhd.report.html import to_html
from bidexhd.report.markdown import to_markdown
from bidexhd.report.media import RenderOptions
from bidexhd.report.per_task import per_task_table
from bidexhd.report.runs import EVALUATION_FILE, Evaluation, ReportInputError, Run, load_runs
from bidexhd.utils.progress import progress


@dataclass(kw_only=True)
class ReportOptions:
    title: str = "BiDexHD results"
    """Page title."""
    budget: str | None = None
    """A sentence stating the compute budget the runs had (the quickstart states its own); shown first."""
    rollouts: int = 3
    """Tasks to render a rollout video of, for the first Table 1 teacher and the first student with checkpoints;
    0: none."""
    rollout_render: RenderOptions = field(default_factory=RenderOptions)
    """Size and length of those videos."""
    show_progress: bool = True
    """Progress bar over the report's stages."""


@dataclass(frozen=True)
class ReportFiles:
    markdown: Path
    html: Path
    document: Document


def build_report(paths: Sequence[str | Path], out_dir: str | Path, options: ReportOptions | None = None) -> ReportFiles:
    """Raises ReportInputError on a run directory without evaluation.json and on evaluations that differ in
    task set, ε set or task-suite version (before writing anything)."""
    options = options or ReportOptions()
    out_dir = Path(out_dir)
    runs = load_runs(list(paths))
    missing = [r.path.as_posix() for r in runs if r.evaluation is None]
    if missing:
        raise ReportInputError(f"no {EVALUATION_FILE} in {', '.join(missing)} (run `bidexhd evaluate --checkpoint "
                               "RUN_DIR` first)")
    evals = rows.evaluations(runs)
    check_comparable(evals)
    taskset = shared_taskset(evals)
    document = Document(options.title, out_dir)
    steps = [("results", lambda: _results(evals, taskset, options)), ("tables", lambda: _tables(evals)),
             ("per task", lambda: _per_task(evals, taskset)), ("learning curves", lambda: _curves(runs, out_dir)),
             ("rollouts", lambda: _rollouts(runs, out_dir, options)), ("runs", lambda: _runs(runs))]
    for _, make in progress(steps, "report", options.show_progress):
        document.sections += make()
    out_dir.mkdir(parents=True, exist_ok=True)
    markdown, html = out_dir / "report.md", out_dir / "report.html"
    markdown.write_text(to_markdown(document))
    html.write_text(to_html(document))
    return ReportFiles(markdown, html, document)


def _results(evals: list[Evaluation], taskset: TaskSetInfo | None, options: ReportOptions) -> list[Section]:
    paragraphs = [options.budget] if options.budget else []
    paragraphs.append("Numbers are what these runs reached. r1: stage-1 success rate; r2: stage-2 tracking rate "
                      "(paper §5.1).")
    modes = rows.modes_run(evals)  # the paper's rows, and the residual ones too once some residual row ran
    skipped = [*rows.not_run(evals, [s for s in (*rows.TABLE1_ROWS, *rows.BASELINE_ROWS) if s.mode in (None, *modes)]),
               *(f"{name} ({'' if mode == rows.ABSOLUTE else mode + ' '}K table)" for mode in modes
                 for name in rows.not_run(evals, rows.K_ROWS[mode]))]
    if skipped:
        paragraphs.append("Not run (no evaluation given, so not shown): " + ", ".join(skipped) + ".")
    no_values = missing_intervals(evals)
    if no_values:
        paragraphs.append("No interval in the cells of " + ", ".join(e.path.as_posix() for e in no_values)
                          + ": written before evaluations stored per-episode values (evaluate again for intervals).")
    others = rows.unmatched(evals)
    if others:
        paragraphs.append("Evaluations that no table below takes (listed in the runs table only): "
                          + ", ".join(e.path.as_posix() for e in others) + ".")
    found = [headline_table(evals, taskset), baseline_table(evals, taskset)]
    return [Section("Results", paragraphs, [t for t in found if t])]


def _runs(runs: list[Run]) -> list[Section]:
    table_rows = [[r.name, r.policy, _variant(r), _scope(r), _number(r.evaluation.iteration),
                   _number(r.env_steps if r.env_steps is not None else r.evaluation.env_steps),
                   f"{r.wall_s / 60:.1f}" if r.wall_s is not None else "--",
                   str(r.config.get(r.policy, {}).get("num_envs", "--")),
                   "--" if r.evaluation.seed is None else str(r.evaluation.seed),
                   str(r.evaluation.episodes_per_task)] for r in runs if r.evaluation]
    table = Table("runs", "Runs in this report", "Iteration and env steps of the evaluated checkpoint "
                  "(env steps summed over envs); wall-clock from the run's metrics.csv; seed from its config.json.",
                  ["Run", "Policy", "Variant", "Group / category", "Iteration", "Env steps", "Wall (min)",
                   "Envs", "Seed", "Eval episodes / task"], table_rows)
    return [Section("Runs in this report", [], [table])]


def _variant(run: Run) -> str:
    e = run.evaluation
    if e.policy == "baseline":
        return f"{e.algo} (zero actions)"
    variant = {"teacher": f"{e.algo} / {e.ablation}",
               "student": f"{e.algo}, K = {e.k_future}, teachers: {e.teacher_algo}"}.get(e.policy, e.algo)
    return f"{variant}, {e.mode} actions"


def _scope(run: Run) -> str:
    e = run.evaluation
    if e.policy == "teacher" or (e.policy == "baseline" and len(e.groups) == 1):
        return f"({', '.join(e.groups[0])})"
    return f"{len(e.groups)} group(s)" if e.policy == "baseline" else f"{e.category}: {len(e.groups)} group(s)"


def _number(value: int | None) -> str:
    return "--" if value is None else f"{value:,}"


def _tables(evals: list[Evaluation]) -> list[Section]:
    """The appendix tables of the rows that ran; sections without a table are left out."""
    flagged = hold_flag_table(evals)  # None without a hold-still baseline
    sections = [Section("Per sub-task (appendix C.1)", [], [*tables.subtask_tables(evals), *filter(None, [flagged])]),
                Section("Students per category (appendix C.2)", [], tables.category_tables(evals)),
                Section("ε sensitivity and K future steps", [],
                        [t for mode in rows.MODES for t in (tables.epsilon_table(evals, mode=mode),
                                                            tables.k_table(evals, mode=mode)) if t])]
    return [s for s in sections if s.tables]


def _per_task(evals: list[Evaluation], taskset: TaskSetInfo | None) -> list[Section]:
    table = per_task_table(evals, taskset)
    return [Section("Per task", [], [table])] if table else []


def _curves(runs: list[Run], out_dir: Path) -> list[Section]:
    """One figure per teacher group and one per student/BC category."""
    by_figure: dict[str, list[Run]] = {}
    for run in runs:
        if not run.metrics.get("env_steps"):
            continue
        e = run.evaluation
        scope = f"teachers ({', '.join(e.groups[0])})" if e.policy == "teacher" else f"students and BC, {e.category}"
        by_figure.setdefault(scope, []).append(run)
    images = []
    for index, (scope, members) in enumerate(sorted(by_figure.items())):
        path = plot_curves([(r.name, r.metrics) for r in members], out_dir / "figures" / f"curves_{index}.png",
                           title=scope)
        images.append(Image(path, f"Learning curves, {scope}: moving averages over finished training episodes."))
    return [Section("Learning curves", [] if images else ["No run has metrics.csv rows."], images=images)]


def _rollouts(runs: list[Run], out_dir: Path, options: ReportOptions) -> list[Section]:
    """Videos of the first Table 1 teacher (BiDexHD-IPPO first, then its residual twin) and the first student or
    BC run that have checkpoints, `options.rollouts` tasks each."""
    if options.rollouts <= 0:
        return []
    specs = sorted(rows.TEACHER_ROWS, key=lambda spec: spec.paper != "BiDexHD-IPPO")
    with_checkpoints = [r for r in runs if (r.path / "checkpoints").is_dir()]
    teachers = [r for spec in specs for r in with_checkpoints if spec.matches(r.evaluation)]
    students = [r for r in with_checkpoints if r.evaluation.policy in ("student", "bc")]
    chosen = [*teachers[:1], *students[:1]]
    if not chosen:
        return [Section("Rollouts", ["No teacher or student run directory with checkpoints was given: nothing to "
                                     "render."])]
    from bidexhd.report.media import checkpoint_rollouts

    paragraphs, videos = [], []
    for index, run in enumerate(chosen):
        groups = [tuple(g) for g in run.evaluation.groups]
        try:
            rollouts = checkpoint_rollouts(run.path, groups, out_dir / "media", count=options.rollouts,
                                           options=options.rollout_render, prefix=f"rollout{index}")
        except Exception as error:  # rendering needs EGL; the report is still useful without videos, so say why
            print(f"warning: rollouts of {run.name} not rendered: {error}")
            paragraphs.append(f"Rollouts of {run.name} could not be rendered: {error}")
            continue
        paragraphs.append(f"{run.name} ({run.evaluation.policy}, its latest checkpoint): deterministic mean actions; "
                          "markers: the tracked object paths and the current reference pose (green in stage 2).")
        videos += [Video(r.video, r.poster, f"{run.name}: {r.caption}") for r in rollouts]
    return [Section("Rollouts", paragraphs, videos=videos)]
