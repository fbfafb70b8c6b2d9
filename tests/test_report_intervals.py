"""What makes report numbers trustworthy: per-episode values, bootstrap intervals, seeds, the paper's numbers beside
ours, the per-task table, and inputs the report refuses to average."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import report_factory as rf
from bidexhd.algorithms.evaluate import evaluate_splits
from bidexhd.cli.main import main
from bidexhd.report import paper_numbers
from bidexhd.report.build import ReportOptions, build_report
from bidexhd.report.estimate import estimate
from bidexhd.report.runs import ReportInputError, load_runs

A, B = ("lift", "utensil", "shape"), ("lift", "vessel", "figure")
OPTIONS = ReportOptions(rollouts=0, show_progress=False)


def evals_of(paths: list[Path]):
    return [r.evaluation for r in load_runs(paths)]


def test_evaluate_splits_stores_every_episode_value_beside_the_means():
    tasks = [SimpleNamespace(task_id=f"t{i}", triplet=A, group=A) for i in range(2)]
    # env i runs task i mod 2: task t0 gets envs 0, 2, 4; task t1 envs 1, 3, 5
    per_env = {"r1@0.1": torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 1.0]), "r2@0.1": torch.linspace(0, 1, 6)}
    splits, _ = evaluate_splits({"train": tasks, "test_comb": [], "test_new": []}, lambda _: per_env, [0.1], 3, "x")
    first, second = splits["train"]["tasks"]
    assert first["episodes_values"]["r1@0.1"] == [1.0, 0.0, 1.0] and second["episodes_values"]["r1@0.1"] == [0, 0, 1]
    assert first["r1@0.1"] == pytest.approx(2 / 3) and first["episodes"] == 3  # the existing keys are unchanged
    assert first["episodes_values"]["r2@0.1"] == [0.0, 0.4, 0.8]


def test_bootstrap_interval_contains_the_mean_and_shrinks_with_more_episodes(tmp_path):
    few = rf.teacher(tmp_path, "few", A, {"train": [[1.0, 0.0, 1.0, 0.0], [1.0, 1.0, 1.0, 0.0]]})
    many = rf.teacher(tmp_path, "many", A, {"train": [[1.0, 0.0, 1.0, 0.0] * 16, [1.0, 1.0, 1.0, 0.0] * 16]})
    cells = [estimate(evals_of([run]), "train", "r1@0.1") for run in (few, many)]
    for cell in cells:
        low, high = cell.interval
        assert cell.mean == pytest.approx(0.625) and 0 <= low < cell.mean < high <= 1
    widths = [c.interval[1] - c.interval[0] for c in cells]
    assert widths[1] < widths[0] / 2  # 16× the episodes: about a quarter of the width
    assert estimate(evals_of([few]), "train", "r1@0.1") == cells[0]  # fixed seed: the same interval every time
    assert cells[0].text() == f"62.50 [{100 * cells[0].interval[0]:.1f}, {100 * cells[0].interval[1]:.1f}]"
    assert cells[1].count_text() == "64 ep × 2 tasks"
    # a task whose episodes all agree has no spread: its interval is the point
    single = rf.teacher(tmp_path, "all-ones", A, {"train": [[1.0] * 8]})
    assert estimate(evals_of([single]), "train", "r1@0.1").interval == (1.0, 1.0)


def test_seeds_of_a_row_give_mean_and_sd_paired_by_seed(tmp_path):
    # group A: seeds 0, 1, 2 reach 0.0, 0.5, 1.0; group B, given in the order seed 2, 1, 0, reaches 0.0, 0.5, 1.0
    runs = [rf.teacher(tmp_path, f"a{s}", A, {"train": [[v, v]]}, seed=s, tasks="a") for s, v in enumerate((0, .5, 1))]
    runs += [rf.teacher(tmp_path, f"b{s}", B, {"train": [[v, v]]}, seed=s, tasks="b")
             for s, v in zip((2, 1, 0), (0, .5, 1), strict=True)]
    one_group = estimate(evals_of(runs[:3]), "train", "r1@0.1")
    assert one_group.mean == pytest.approx(0.5) and one_group.sd == pytest.approx(0.5)
    assert one_group.text().startswith("50.00 ± 50.00 [") and one_group.count_text() == "3 seeds × 2 ep"
    both = estimate(evals_of(runs), "train", "r1@0.1")
    assert both.sd == pytest.approx(0.0)  # seed s of A with seed s of B: (0 + 1) / 2, 0.5, (1 + 0) / 2
    assert both.count_text() == "3 seeds × 2 ep × 2 tasks"
    uneven = estimate(evals_of(runs[:4]), "train", "r1@0.1")  # A has 3 seeds, B 1: the mean pools, no sd
    assert uneven.sd is None and uneven.mean == pytest.approx((0.5 + 0.0) / 2) and uneven.count_text().startswith("1–3")
    files = build_report(runs, tmp_path / "report", OPTIONS)
    ippo = next(row for row in files.document.tables[0].rows if row[:2] == ["BiDexHD-IPPO", "ours: fake.npz, 2 tasks"])
    assert ippo[2].startswith("50.00 ± 0.00 [") and ippo[8] == "3 seeds × 2 ep × 2 tasks"


def test_headline_table_puts_the_papers_labelled_rows_beside_ours_then_the_baselines(tmp_path):
    hold = rf.evaluation("baseline", {"train": [rf.task_row("t0", A, [1.0, 0.0])], "test_comb": [], "test_new": []},
                         algo="hold", groups=[list(A)], checkpoint=None, iteration=0)
    (tmp_path / "hold.json").write_text(json.dumps(hold))
    runs = [rf.teacher(tmp_path, "ippo", A, {"train": [[1.0, 1.0]]}), tmp_path / "hold.json"]
    document = build_report(runs, tmp_path / "report", OPTIONS).document
    headline, baselines = document.tables[:2]
    assert document.sections[0].title == "Results" and headline.key == "table1" and baselines.key == "baselines"
    assert headline.rows[1] == ["BiDexHD-IPPO", "paper, TACO, 141 tasks", "98.71", "78.18", "98.37", "59.94", "75.48",
                                "21.34", "94 tasks", "9 tasks", "38 tasks"]
    assert headline.rows[0][:3] == ["BiDexHD-IPPO", "ours: fake.npz, 1 task", "100.00 [100.0, 100.0]"]
    assert [row[0] for row in baselines.rows] == ["hold-still baseline"]
    assert paper_numbers.LABEL in headline.caption and "Table 1" in headline.caption
    not_run = document.sections[0].paragraphs[1]
    assert not_run.startswith("Not run") and "BiDexHD-PPO," in not_run and "replay baseline" in not_run


def test_per_task_table_has_split_start_distance_hold_flag_and_intervals(tmp_path):
    taskset = tmp_path / "tasks" / "mini.npz"
    taskset.parent.mkdir()
    np.savez(taskset, manifest=np.array(json.dumps({"name": "mini-v1", "tasks": []})))
    (tmp_path / "tasks" / "mini.floating.validation.json").write_text(json.dumps(
        {"reports": [{"task_id": "t/train0", "start_reference_distance": {"left": 0.174, "right": 0.05}}]}))
    splits = {"train": [rf.task_row("t/train0", A, [1.0, 0.0])], "test_comb": [],
              "test_new": [rf.task_row("t/test_new0", A, [0.0, 0.0])]}
    hold = rf.evaluation("baseline", splits, algo="hold", groups=[list(A)], taskset=str(taskset))
    (tmp_path / "hold.json").write_text(json.dumps(hold))
    teacher = rf.teacher(tmp_path, "ippo", A, {"train": [[1.0, 1.0]], "test_new": [[1.0, 0.0]]}, tasks="t",
                         taskset=str(taskset))
    document = build_report([teacher, tmp_path / "hold.json"], tmp_path / "report", OPTIONS).document
    table = next(t for t in document.tables if t.key == "per-task")
    assert table.headers[:5] == ["Task", "Sub-task", "Split", "Start→ref. left / right (cm)", "Hold meets stage 1"]
    rows = {row[0]: row for row in table.rows}
    assert rows["t/train0"][2:6] == ["Train", "17.4 / 5.0", "yes (50 %)", "100.00 [100.0, 100.0]"]
    assert rows["t/test_new0"][2:5] == ["Test New", "--", "no"]  # no validation report row for it
    assert rows["t/test_new0"][5].startswith("50.00 [")
    assert "mini.floating.validation.json" in table.caption and "BiDexHD-IPPO 2 ep" in table.caption
    assert "ours: mini-v1, 2 tasks" in document.tables[0].rows[0]  # the task-suite version names our rows


def test_old_evaluations_without_episode_values_render_without_interval_and_say_so_once(tmp_path):
    runs = [rf.teacher(tmp_path, "old", A, {"train": [0.5]}), rf.teacher(tmp_path, "new", B, {"train": [[1.0, 0.0]]})]
    files = build_report(runs, tmp_path / "report", OPTIONS)
    cells = {tuple(row[:2]): row[2] for row in files.document.tables[1].rows}  # IPPO per sub-task
    assert cells[("lift", "(lift, utensil, shape)")] == "50.00"
    assert cells[("lift", "(lift, vessel, figure)")].startswith("50.00 [")
    assert cells[("Average", "--")] == "50.00"  # one task without episodes: the average has no interval either
    markdown = files.markdown.read_text()
    assert markdown.count("No interval in the cells of") == 1 and "old/evaluation.json" in markdown.split(
        "No interval in the cells of")[1].split("\n")[0]


def test_mismatched_task_sets_epsilons_and_suites_are_refused_naming_the_inputs(tmp_path):
    def refused(*runs) -> str:
        with pytest.raises(ReportInputError, match="refusing to average") as error:
            build_report(runs, tmp_path / "report", OPTIONS)
        return str(error.value)

    one = rf.teacher(tmp_path, "one", A, {"train": [0.5]}, taskset="tasks/one.npz")
    two = rf.teacher(tmp_path, "two", B, {"train": [0.5]}, taskset="tasks/two.npz")
    message = refused(one, two)
    assert "task sets differ" in message and "tasks/one.npz" in message and "tasks/two.npz" in message
    assert "one/evaluation.json" in message and "two/evaluation.json" in message
    strict = rf.teacher(tmp_path, "strict", B, {"train": [0.5]}, thresholds=[0.1], taskset="tasks/one.npz")
    assert "ε sets (thresholds) differ: [0.05, 0.075, 0.1]" in refused(one, strict)
    moved = rf.evaluation("teacher", {"train": [], "test_comb": [], "test_new": [rf.task_row("one/train0", A, 0.5)]},
                          group=list(A), algo="ppo", ablation="none", taskset="tasks/one.npz")
    message = refused(one, rf.make_run(tmp_path, "moved", moved))  # same file name, but a task changed split
    assert "task 'one/train0' is Train in" in message and "but Test New in" in message and "moved" in message

    def taskset(name: str, suite: str, tasks: list[str]) -> str:
        path = tmp_path / name
        np.savez(path, manifest=np.array(json.dumps({"name": suite, "tasks": tasks})))
        return str(path)

    v1, v2 = taskset("a.npz", "bench-v1", ["x"]), taskset("b.npz", "bench-v2", ["x"])
    message = refused(rf.teacher(tmp_path, "v1", A, {"train": [0.5]}, taskset=v1),
                      rf.teacher(tmp_path, "v2", B, {"train": [0.5]}, taskset=v2))
    assert "task-suite versions (task set names) differ: bench-v1" in message and "bench-v2" in message
    same, other = taskset("copy.npz", "bench-v1", ["x"]), taskset("other.npz", "bench-v1", ["y"])
    build_report([rf.teacher(tmp_path, "c1", A, {"train": [0.5]}, taskset=v1),
                  rf.teacher(tmp_path, "c2", B, {"train": [0.5]}, taskset=same)], tmp_path / "ok", OPTIONS)
    assert "task sets differ" in refused(rf.teacher(tmp_path, "o1", A, {"train": [0.5]}, taskset=v1),
                                         rf.teacher(tmp_path, "o2", B, {"train": [0.5]}, taskset=other))


def test_a_run_directory_without_evaluation_is_named_in_a_one_line_error(tmp_path, capsys):
    evaluated = rf.teacher(tmp_path, "evaluated", A, {"train": [0.5]})
    bare = rf.make_run(tmp_path, "bare", None)
    assert main(["report", str(evaluated), str(bare), "--out", str(tmp_path / "report"), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "no evaluation.json in" in error and str(bare) in error
    assert str(evaluated) not in error
