"""Deterministic evaluation of a teacher checkpoint: JSON schema, per-split batches, empty splits."""

from __future__ import annotations

import functools
import json
import math
import tempfile
from pathlib import Path

import pytest

from bidexhd.algorithms.evaluate import SCHEMA_VERSION
from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
from bidexhd.algorithms.train_teacher import train_teacher
from bidexhd.cli.main import main
from bidexhd.tasks.taskset import SPLITS, TaskSet
from test_train_teacher import tiny_config, tiny_taskset_file

KEYS = [f"{m}@{eps}" for eps in ("0.05", "0.075", "0.1") for m in ("r1", "r2")]


@functools.cache
def trained_run() -> Path:
    run = Path(tempfile.mkdtemp(prefix="bidexhd-eval-")) / "run"
    train_teacher(tiny_config(iterations=1), run, show_progress=False)
    return run


@functools.cache
def taskset_with_every_split() -> Path:
    """The tiny task set (Train 2, Test Comb 0, Test New 2) with one Test New task relabelled Test Comb."""
    taskset = TaskSet.load(tiny_taskset_file())
    next(t for t in taskset.tasks if t.split == "test_new").split = "test_comb"
    return taskset.save(Path(tempfile.mkdtemp(prefix="bidexhd-eval-")) / "tasks.npz")


def test_schema_per_task_rows_and_means():
    result = evaluate_checkpoint(trained_run(), episodes=2, nthread=1)
    taskset = TaskSet.load(tiny_taskset_file())
    assert result["schema_version"] == SCHEMA_VERSION and result["deterministic"] is True
    assert result["group"] == ["pour", "vessel", "vessel"] and result["algo"] == "ippo"
    assert result["iteration"] == 1 and result["thresholds"] == [0.05, 0.075, 0.1]
    assert result["checkpoint"].endswith("iter_0000001.pt")
    assert set(result["splits"]) == set(SPLITS)
    for split, entry in result["splits"].items():
        expected = [t.task_id for t in taskset.select(tuple(result["group"]), split)]
        assert [t["task_id"] for t in entry["tasks"]] == expected and entry["num_tasks"] == len(expected)
        assert entry["empty"] is (not expected)
        if not expected:
            continue
        for task in entry["tasks"]:
            assert task["episodes"] == 2 and all(0.0 <= task[k] <= 1.0 for k in KEYS)
        for k in KEYS:
            assert math.isclose(entry["mean"][k], sum(t[k] for t in entry["tasks"]) / len(entry["tasks"]))
    json.dumps(result)  # plain JSON throughout


def test_an_empty_split_says_so_and_is_left_out_of_unseen():
    result = evaluate_checkpoint(trained_run(), episodes=1, nthread=1)
    empty = result["splits"]["test_comb"]  # the tiny task set has no Test Comb task
    assert empty["empty"] is True and empty["tasks"] == [] and empty["mean"] is None and "no test_comb" in empty["note"]
    assert result["unseen"]["splits"] == ["test_new"]
    assert result["unseen"]["mean"] == result["splits"]["test_new"]["mean"]


def test_unseen_is_the_mean_of_both_test_splits():
    result = evaluate_checkpoint(trained_run(), taskset=taskset_with_every_split(), episodes=1, nthread=1)
    splits = result["splits"]
    assert [splits[s]["num_tasks"] for s in SPLITS] == [2, 1, 1]
    assert result["unseen"]["splits"] == ["test_comb", "test_new"]
    for k in KEYS:
        both = (splits["test_comb"]["mean"][k] + splits["test_new"]["mean"][k]) / 2
        assert math.isclose(result["unseen"]["mean"][k], both)


def test_evaluation_is_deterministic():
    first = evaluate_checkpoint(trained_run(), episodes=1, nthread=1)
    assert evaluate_checkpoint(trained_run(), episodes=1, nthread=1)["splits"] == first["splits"]


def test_cli_writes_json_and_prints_a_table(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--checkpoint", str(trained_run()), "--out", str(out), "--episodes", "1",
                 "--nthread", "1"]) == 0
    printed = capsys.readouterr().out
    assert "split" in printed and "mean" in printed and json.loads(out.read_text())["schema_version"] == 1
    assert main(["evaluate", "--checkpoint", str(tmp_path / "missing.pt")]) == 2
    with pytest.raises(ValueError, match="episodes"):
        evaluate_checkpoint(trained_run(), episodes=0)
