"""Action modes in the report: a residual-mode policy is its own row beside the paper's absolute-mode method."""

from __future__ import annotations

import json

import report_factory as rf
from bidexhd.report import paper_numbers, rows, tables
from bidexhd.report.build import ReportOptions, build_report
from bidexhd.report.headline import PAPER_BESIDE_OTHER_MODE, headline_table
from bidexhd.report.runs import load_runs

A = ("lift", "utensil", "shape")
RESIDUAL_IPPO = "BiDexHD-IPPO, residual (ours: demo-guided)"
OPTIONS = ReportOptions(rollouts=0, show_progress=False)


def evals_of(paths):
    return rows.evaluations(load_runs(paths))


def test_residual_and_absolute_teachers_of_one_group_are_two_rows_and_seeds_of_a_mode_pool(tmp_path):
    runs = [rf.teacher(tmp_path, "abs", A, {"train": [[1.0, 1.0]]}, tasks="t"),  # no "action_mode": absolute
            *(rf.teacher(tmp_path, f"res{s}", A, {"train": [[v, v]]}, seed=s, tasks="t", action_mode="residual")
              for s, v in ((0, 0.0), (1, 0.5)))]
    table = headline_table(evals_of(runs), None)
    assert [row[:2] for row in table.rows] == [["BiDexHD-IPPO", "ours: task set not named, 1 task"],
                                               ["BiDexHD-IPPO", paper_numbers.LABEL],
                                               [RESIDUAL_IPPO, "ours: task set not named, 1 task"],
                                               ["BiDexHD-IPPO", PAPER_BESIDE_OTHER_MODE]]
    assert table.rows[0][2].startswith("100.00 [") and table.rows[0][8] == "2 ep"  # not averaged with residual
    # the two residual seeds pool: mean 0.25, sd over seeds 0.354
    assert table.rows[2][2].startswith("25.00 ± 35.36 [") and table.rows[2][8] == "2 seeds × 2 ep"
    assert table.rows[3][2:] == table.rows[1][2:]  # the paper's BiDexHD-IPPO beside both
    assert "residual action mode" in table.caption
    assert "residual" not in headline_table(evals_of(runs[:1]), None).caption  # said only where a residual row ran
    subtasks = [t.title for t in tables.subtask_tables(evals_of(runs))]
    assert subtasks == ["BiDexHD-IPPO per sub-task, ε = 0.1", f"{RESIDUAL_IPPO} per sub-task, ε = 0.1"]


def test_a_students_mode_comes_from_its_run_config_and_names_its_tables(tmp_path):
    runs = [rf.student(tmp_path, "abs", {A: {"train": [[1.0, 1.0]]}}),  # no mode anywhere: absolute
            rf.student(tmp_path, "res", {A: {"train": [[0.5, 0.5]]}}, action_mode="residual"),
            rf.student(tmp_path, "res-k0", {A: {"train": [[0.0, 0.0]]}}, action_mode="residual", k_future=0),
            rf.teacher(tmp_path, "delta", A, {"train": [0.5]}, action_mode="delta")]  # a mode without rows
    teacher = rf.teacher(tmp_path, "overrides", A, {"train": [0.2]})  # an older run: only its config says
    config = json.loads((teacher / "config.json").read_text())
    config["teacher"]["env_overrides"] = {"action_mode": "residual"}
    (teacher / "config.json").write_text(json.dumps(config))
    files = build_report([*runs, teacher], tmp_path / "report", OPTIONS)
    table1 = {row[0]: row[2:] for row in files.document.tables[0].rows if row[1].startswith("ours")}
    assert list(table1) == [RESIDUAL_IPPO, "BiDexHD-IPPO+DAgger", "BiDexHD-IPPO+DAgger, residual (ours: demo-guided)"]
    assert [table1[name][0].split(" ")[0] for name in table1] == ["20.00", "100.00", "50.00"]
    by_key = {t.key: t for t in files.document.tables}
    assert {"k-future", "k-future-residual", "epsilon", "epsilon-residual"} <= set(by_key)
    assert by_key["k-future-residual"].headers[1:] == ["K = 0", f"K = 0 ({paper_numbers.LABEL})", "K = 5",
                                                       f"K = 5 ({paper_numbers.LABEL})"]
    assert "absolute actions" in by_key["k-future-residual"].caption
    k_residual = {row[0]: row[1:] for row in by_key["k-future-residual"].rows}
    assert [c.split(" ")[0] for c in k_residual["Train r1 (%)"]] == ["0.00", "98.01", "50.00", "99.38"]
    assert by_key["k-future"].headers[1:] == ["K = 5", f"K = 5 ({paper_numbers.LABEL})"]  # the absolute student
    paragraphs = files.document.sections[0].paragraphs
    not_run = next(p for p in paragraphs if p.startswith("Not run"))
    assert "BiDexHD-PPO, residual (ours: demo-guided)" in not_run and "K = 1 (residual K table)" in not_run
    assert RESIDUAL_IPPO + "," not in not_run
    unmatched = next(p for p in paragraphs if p.startswith("Evaluations that no table"))
    assert "delta/evaluation.json" in unmatched and "overrides" not in unmatched


def test_a_teacher_around_searched_grasps_is_its_own_row_not_a_seed_of_the_residual_one(tmp_path):
    from bidexhd.sim.env_config import EnvConfig, action_label

    searched = EnvConfig(action_mode="residual")
    searched.reference.grasp_search.enabled = True
    assert action_label(searched) == "residual+grasps"
    absolute = EnvConfig()
    absolute.reference.grasp_search.enabled = True  # no residual: the searched grasps change nothing it does
    assert action_label(absolute) == "absolute" and action_label(EnvConfig(action_mode="residual")) == "residual"
    runs = [rf.teacher(tmp_path, "res", A, {"train": [[0.0, 0.0]]}, tasks="t", action_mode="residual"),
            rf.teacher(tmp_path, "grasps", A, {"train": [[1.0, 1.0]]}, tasks="t", action_mode="residual+grasps")]
    table = headline_table(evals_of(runs), None)
    names = [row[0] for row in table.rows]
    assert names[0] == RESIDUAL_IPPO and names[2] == "BiDexHD-IPPO, residual, searched grasps (ours: demo-guided)"
    assert table.rows[0][2].startswith("0.00 [") and table.rows[2][2].startswith("100.00 [")  # not pooled
    assert "searched grasps" in table.caption
