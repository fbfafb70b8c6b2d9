"""Reports from small fixture runs: what each table cell averages, rows that ran, files the report references."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import pytest

import report_factory as rf
from bidexhd.cli.main import main
from bidexhd.report import paper_numbers, rows, tables
from bidexhd.report.build import ReportOptions, build_report
from bidexhd.report.cells import NOT_RUN
from bidexhd.report.document import Table
from bidexhd.report.headline import headline_table
from bidexhd.report.runs import ReportInputError, load_run, load_runs

A, B = ("lift", "utensil", "shape"), ("lift", "vessel", "figure")


@pytest.fixture
def runs(tmp_path) -> list[Path]:
    root = tmp_path / "runs"
    return [rf.teacher(root, "ippo-a", A, {"train": [1.0, 0.5], "test_new": [0.2]}),
            rf.teacher(root, "ippo-b", B, {"train": [0.25], "test_comb": [0.4]}),
            rf.teacher(root, "ppo-a", A, {"train": [0.6]}, algo="ppo"),
            rf.student(root, "student-k5", {A: {"train": [1.0, 0.0], "test_new": [0.3]}, B: {"train": [0.5]}}),
            rf.student(root, "student-k0", {A: {"train": [0.2]}}, k_future=0),
            rf.student(root, "bc", {A: {"train": [0.0]}}, policy="bc"),
            rf.teacher(root, "mappo-a", A, {"train": [0.9]}, algo="mappo")]  # in no table


def rows_by_name(table: Table) -> dict[str, list[str]]:
    return {row[0]: row[1:] for row in table.rows}


def ours(table: Table) -> dict[str, list[str]]:
    """Our rows of the headline table (not the paper's), without the Source column."""
    return {row[0]: row[2:] for row in table.rows if row[1].startswith("ours")}


def test_table1_averages_groups_then_tasks_and_shows_only_rows_that_ran(runs):
    evals = rows.evaluations(load_runs(runs))
    table = headline_table(evals, None)
    ran = ours(table)
    assert list(ran) == ["BiDexHD-PPO", "BiDexHD-IPPO", "BC", "BiDexHD-IPPO+DAgger"]  # the others did not run
    # IPPO: Train r1 = mean(group A (1.0 + 0.5) / 2, group B 0.25) = 0.5, not the task mean 0.583; r2 is half of r1
    assert ran["BiDexHD-IPPO"][:6] == ["50.00", "25.00", "40.00", "20.00", "20.00", "10.00"]
    assert ran["BiDexHD-IPPO"][6:] == ["2 ep × 3 tasks", "2 ep", "2 ep"]  # n per split
    assert ran["BiDexHD-PPO"][:6] == ["60.00", "30.00", "--", "--", "--", "--"]
    assert ran["BC"][:2] == ["0.00", "0.00"]
    assert ran["BiDexHD-IPPO+DAgger"][:6] == ["50.00", "25.00", "--", "--", "30.00", "15.00"]  # K = 5 only
    assert [row[1] for row in table.rows].count(paper_numbers.LABEL) == 4  # one paper row beside each of ours


def test_subtask_category_epsilon_and_k_tables(runs):
    evals = rows.evaluations(load_runs(runs))
    by_title = {t.title.split(" per sub-task")[0]: t for t in tables.subtask_tables(evals)}
    assert list(by_title) == ["BiDexHD-PPO", "BiDexHD-IPPO"]
    ippo = rows_by_name(by_title["BiDexHD-IPPO"])
    assert [row[1] for row in by_title["BiDexHD-IPPO"].rows] == ["(lift, utensil, shape)", "(lift, vessel, figure)",
                                                                   "--"]
    assert ippo["Average"][1:7] == ["50.00", "25.00", "40.00", "20.00", "20.00", "10.00"]
    assert by_title["BiDexHD-IPPO"].rows[0][2:4] == ["75.00", "37.50"]
    assert [row[1] for row in by_title["BiDexHD-PPO"].rows] == ["(lift, utensil, shape)", "--"]  # PPO ran A only
    categories = {t.key: t for t in tables.category_tables(evals)}
    dagger = rows_by_name(categories["category-bidexhd-ippo-dagger-eps0.1"])
    assert dagger["lift (2)"][:2] == ["50.00", "25.00"] and dagger["Average"] == dagger["lift (2)"]
    assert "category-bidexhd-ppo-dagger-eps0.1" not in categories  # not run: no table
    epsilon = rows_by_name(tables.epsilon_table(evals))
    assert epsilon["Train r1 (%)"][::2] == ["25.00", "37.50", "50.00"]
    assert epsilon["Train r1 (%)"][1::2] == ["96.87", "98.27", "99.38"]  # the paper's Table 3 beside ours
    k = tables.k_table(evals)
    assert k.headers[1:] == ["K = 0", f"K = 0 ({paper_numbers.LABEL})", "K = 5", f"K = 5 ({paper_numbers.LABEL})"]
    assert rows_by_name(k)["Train r1 (%)"] == ["20.00", "98.01", "50.00", "99.38"]
    assert rows_by_name(k)["Test New r1 (%)"] == ["--", "93.96", "30.00", "94.79"]


def test_report_files_reference_only_what_exists(runs, tmp_path):
    files = build_report(runs, tmp_path / "report", ReportOptions(rollouts=0, budget="Budget: fixtures.",
                                                                  show_progress=False))
    markdown, html = files.markdown.read_text(), files.html.read_text()
    document = files.document
    assert document.sections[0].title == "Results" and document.tables[0].key == "table1"  # results first
    # Table 1, 2 sub-task, 4 category (BC; IPPO+DAgger at 3 ε), ε and K, per task, runs
    assert len(document.tables) == 1 + 2 + 4 + 2 + 1 + 1
    for table in document.tables:
        assert f"**{table.title}**" in markdown and f'data-key="{table.key}"' in html
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)
    assert len(links) == len(document.images) == 3  # one figure per teacher group, one for the lift students
    for link in links:
        path = files.markdown.parent / link
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", link
    embedded = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(embedded) == len(links)
    assert all(base64.b64decode(data)[:4] == b"\x89PNG" for data in embedded)
    assert "Budget: fixtures." in markdown and "http" not in html  # self-contained: nothing to fetch
    assert f"| {NOT_RUN} |" not in markdown  # what did not run is one line, not cells
    not_run = markdown.split("Not run (no evaluation given, so not shown): ")[1].split("\n")[0]
    assert "BiDexHD-PPO+DAgger" in not_run and "K = 1 (K table)" in not_run and "BiDexHD-IPPO," not in not_run
    listed = markdown.split("Evaluations that no table below takes")[1].split("\n")[0]
    assert "mappo-a" in listed and "student-k0" not in listed  # K = 0 is in the K table


def test_bad_inputs_name_the_file_and_field(runs, tmp_path):
    evaluation = runs[0] / "evaluation.json"
    data = json.loads(evaluation.read_text())
    del data["splits"]["train"]["tasks"][0]["task_id"]
    evaluation.write_text(json.dumps(data))
    with pytest.raises(ReportInputError, match=r"evaluation\.json: missing field 'splits\.train\.tasks\[0\]\.task_id'"):
        load_run(runs[0])
    evaluation.write_text(json.dumps({**data, "schema_version": 2}))
    with pytest.raises(ReportInputError, match="schema_version"):
        load_run(runs[0])
    evaluation.write_text("{not json")
    with pytest.raises(ReportInputError, match="not valid JSON"):
        load_run(runs[0])
    (runs[1] / "metrics.csv").write_text("iteration,env_steps\n1,abc\n")
    with pytest.raises(ReportInputError, match=r"metrics\.csv: line 2, column 'env_steps'"):
        load_run(runs[1])
    with pytest.raises(ReportInputError, match="no such run directory"):
        load_run(tmp_path / "missing")
    student = json.loads((runs[3] / "evaluation.json").read_text())
    del student["splits"]["train"]["tasks"][0]["group"]  # a student's rows must name their group
    (runs[3] / "evaluation.json").write_text(json.dumps(student))
    with pytest.raises(ReportInputError, match=r"splits\.train\.tasks\[0\]\.group"):
        load_run(runs[3])


def test_cli_writes_both_files_and_reports_errors(runs, tmp_path, capsys):
    out = tmp_path / "cli-report"
    assert main(["report", *map(str, runs), "--out", str(out), "--rollouts", "0", "--no-progress"]) == 0
    assert (out / "report.md").is_file() and (out / "report.html").is_file()
    assert str(out / "report.html") in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no such run directory" in capsys.readouterr().err


@pytest.mark.slow
def test_rollout_videos_of_a_real_teacher_are_linked_and_embedded(tmp_path):
    from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
    from bidexhd.algorithms.train_teacher import train_teacher
    from bidexhd.report.media import RenderOptions
    from test_train_teacher import tiny_config

    assert RenderOptions().width >= 480  # real reports: fingers visible; tiny below only to keep the test fast
    run = tmp_path / "teacher"
    train_teacher(tiny_config(iterations=1), run, show_progress=False)
    (run / "evaluation.json").write_text(json.dumps(evaluate_checkpoint(run, episodes=1, nthread=1)))
    small = RenderOptions(width=96, height=72, max_frames=4)
    files = build_report([run], tmp_path / "report", ReportOptions(rollouts=2, rollout_render=small,
                                                                    show_progress=False))
    videos = files.document.videos
    assert len(videos) == 2 and all(v.path.suffix == ".mp4" and v.path.read_bytes()[4:8] == b"ftyp" for v in videos)
    assert all(v.poster.read_bytes()[:4] == b"\x89PNG" for v in videos)
    markdown, html = files.markdown.read_text(), files.html.read_text()
    assert all(f"]({v.path.relative_to(files.markdown.parent).as_posix()})" in markdown for v in videos)
    assert html.count('src="data:video/mp4;base64,') == 2 and html.count("<video ") == 2
    # captioned with task, split, policy and the episode's r1/r2; one task of each split the group has
    assert "Train · teacher ippo" in videos[0].caption and "Test New · teacher ippo" in videos[1].caption
    assert all(" r1 = " in v.caption and " r2 = " in v.caption for v in videos)


def test_learning_curves_against_cpu_time(tmp_path):
    from PIL import Image

    from bidexhd.report.curves import plot_curves

    metrics = {"env_steps": [512.0, 1024.0], "cpu_s": [30.0, 61.0], "wall_s": [40.0, 80.0],
               "r1@0.1": [0.0, 0.5], "r2@0.1": [0.0, 0.2], "mean_reward": [-1.0, -0.5]}
    path = plot_curves([("ippo", metrics)], tmp_path / "cpu.png", x_axis="cpu_s")
    assert Image.open(path).size[0] > 100
    with pytest.raises(ValueError, match="x_axis"):
        plot_curves([("ippo", metrics)], tmp_path / "bad.png", x_axis="iterations")
    with pytest.raises(ValueError, match="no run"):  # a run that never logged CPU time has nothing to draw
        plot_curves([("old", {k: v for k, v in metrics.items() if k != "cpu_s"})], tmp_path / "old.png", x_axis="cpu_s")
