"""`evaluate` never loses a result: it refuses a task set without the run's tasks, refuses to replace an
evaluation of another task set (unless --overwrite), writes atomically, and respects the run directory's lock."""

from __future__ import annotations

import functools
import json
import shutil
import tempfile
from pathlib import Path

import pytest

from bidexhd.algorithms.evaluation_file import write_evaluation
from bidexhd.algorithms.train_teacher import train_teacher
from bidexhd.cli.main import main
from bidexhd.tasks.fingerprint import taskset_fingerprint
from bidexhd.tasks.taskset import TaskSet
from test_evaluate import taskset_with_every_split
from test_run_lock import hold_in_another_process
from test_train_teacher import tiny_config, tiny_taskset_file


@functools.cache
def taskset_with_other_ids() -> Path:
    """The tiny task set's tasks under other ids: a task set that lacks every task the run trained on."""
    taskset = TaskSet.load(tiny_taskset_file())
    for task in taskset.tasks:
        task.task_id += "-other"
    return taskset.save(Path(tempfile.mkdtemp(prefix="bidexhd-eval-")) / "other.npz")


def evaluate(run: Path, *extra: str) -> int:
    return main(["evaluate", "--checkpoint", str(run), "--episodes", "1", "--nthread", "1", "--no-progress", *extra])


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@functools.cache
def trained_and_evaluated_run() -> Path:
    run = Path(tempfile.mkdtemp(prefix="bidexhd-eval-")) / "run"
    train_teacher(tiny_config(iterations=1), run, show_progress=False)
    assert evaluate(run) == 0
    return run


@pytest.fixture
def evaluated_run(tmp_path, capsys) -> Path:
    """A copy of a run with its evaluation.json (on the tiny task set), for each test to damage."""
    run = shutil.copytree(trained_and_evaluated_run(), tmp_path / "run")
    capsys.readouterr()
    return run


def test_a_task_set_without_the_runs_tasks_is_refused_and_the_evaluation_kept(evaluated_run, capsys):
    good = (evaluated_run / "evaluation.json").read_bytes()
    trained = json.loads(good)["splits"]["train"]["tasks"]
    assert evaluate(evaluated_run, "--taskset", str(taskset_with_other_ids())) == 2  # this, before "holds an
    line = one_error_line(capsys)  # evaluation on another task set": the first thing to fix
    assert f"lacks 2 of the 2 tasks checkpoint {evaluated_run}" in line and trained[0]["task_id"] in line
    assert str(taskset_with_other_ids()) in line and str(tiny_taskset_file()) in line
    assert (evaluated_run / "evaluation.json").read_bytes() == good


def test_an_evaluation_of_another_task_set_is_replaced_only_with_overwrite(evaluated_run, capsys):
    path = evaluated_run / "evaluation.json"
    good = path.read_bytes()
    assert json.loads(good)["taskset_fingerprint"] == taskset_fingerprint(tiny_taskset_file())
    other = str(taskset_with_every_split())  # holds the run's tasks, one split relabelled: another task set
    assert evaluate(evaluated_run, "--taskset", other) == 2
    assert "holds an evaluation on task set" in one_error_line(capsys) and path.read_bytes() == good
    assert evaluate(evaluated_run, "--taskset", other, "--out", str(evaluated_run / "other.json")) == 0
    assert evaluate(evaluated_run, "--taskset", other, "--overwrite") == 0
    assert json.loads(path.read_text())["taskset"] == other
    assert evaluate(evaluated_run, "--taskset", other) == 0  # the same task set again: a plain re-evaluation


def test_files_without_a_fingerprint_compare_the_task_set_path_and_non_evaluations_are_kept(evaluated_run, capsys):
    path = evaluated_run / "evaluation.json"
    legacy = json.loads(path.read_text())
    del legacy["taskset_fingerprint"]
    legacy["taskset"] = "tasks/elsewhere.npz"
    path.write_text(json.dumps(legacy))
    assert evaluate(evaluated_run) == 2 and "tasks/elsewhere.npz" in one_error_line(capsys)
    notes = evaluated_run / "notes.json"
    notes.write_text("my notes, not an evaluation")
    assert evaluate(evaluated_run, "--out", str(notes)) == 2
    assert "not an evaluation JSON" in one_error_line(capsys) and notes.read_text() == "my notes, not an evaluation"


def test_the_json_is_written_atomically(tmp_path):
    out = tmp_path / "evaluation.json"
    out.write_text("{}")
    unserialisable = {"taskset": "t.npz", "taskset_fingerprint": "sha256:0", "splits": {}, "x": object()}
    with pytest.raises(TypeError):
        write_evaluation(out, unserialisable, overwrite=True)
    assert out.read_text() == "{}" and [p.name for p in tmp_path.iterdir()] == ["evaluation.json"]


def test_evaluating_into_a_run_directory_another_process_writes_is_refused(evaluated_run, capsys):
    holder = hold_in_another_process(evaluated_run)
    try:
        assert evaluate(evaluated_run) == 2
        assert f"in use by pid {holder.pid}" in one_error_line(capsys)
    finally:
        holder.kill()
        holder.wait()
