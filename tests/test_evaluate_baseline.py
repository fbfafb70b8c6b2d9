"""Baseline policies (hold still, replay) evaluated like checkpoints, their report rows and CLI errors."""

from __future__ import annotations

import functools
import json
import math
import tempfile
from pathlib import Path

import torch

import report_factory as rf
from bidexhd.algorithms.evaluate import SCHEMA_VERSION
from bidexhd.algorithms.evaluate_baseline import (
    baseline_env_config,
    evaluate_baseline,
    zero_actions,
)
from bidexhd.cli.main import main
from bidexhd.report import paper_numbers, rows, tables
from bidexhd.report.build import ReportOptions, build_report
from bidexhd.report.consistency import taskset_info
from bidexhd.report.headline import baseline_table, headline_table
from bidexhd.report.hold import FLAG_HEADER, hold_flag_table
from bidexhd.report.per_task import per_task_table
from bidexhd.report.runs import load_runs
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import SPLITS, TaskSet
from factories import suite_taskset_file

GROUP = ("pour", "vessel", "vessel")
KEYS = [f"{m}@{eps}" for eps in ("0.05", "0.075", "0.1") for m in ("r1", "r2")]


@functools.cache
def tiny_taskset() -> Path:
    """Four pour pairs of the default task suite: Train 2, Test Comb 0, Test New 2."""
    return suite_taskset_file(GROUP, 4, min_group_size_for_test=4, train_fraction=0.5)


@functools.cache
def hold_result(group: tuple[str, str, str] = GROUP) -> dict:
    return evaluate_baseline("hold", tiny_taskset(), group=group, episodes=2, nthread=1)


def saved(result: dict, name: str) -> Path:
    path = Path(tempfile.mkdtemp(prefix="bidexhd-baseline-")) / name
    path.write_text(json.dumps(result))
    return path


def test_hold_baseline_writes_the_checkpoint_schema():
    result = hold_result()
    assert result["schema_version"] == SCHEMA_VERSION and result["deterministic"] is True
    assert (result["policy"], result["algo"], result["checkpoint"]) == ("baseline", "hold", None)
    assert (result["iteration"], result["env_steps"], result["episodes_per_task"]) == (0, 0, 2)
    assert result["group"] == list(GROUP) and result["groups"] == [list(GROUP)] and result["action_mode"] == "delta"
    assert result["thresholds"] == [0.05, 0.075, 0.1] and set(result["splits"]) == set(SPLITS)
    taskset = TaskSet.load(tiny_taskset())
    for split, entry in result["splits"].items():
        expected = [t.task_id for t in taskset.select(GROUP, split)]
        assert [t["task_id"] for t in entry["tasks"]] == expected and entry["empty"] is (not expected)
        for task in entry["tasks"]:
            assert task["episodes"] == 2 and task["group"] == list(GROUP) and all(0 <= task[k] <= 1 for k in KEYS)
        if expected:
            assert all(math.isclose(entry["mean"][k], sum(t[k] for t in entry["tasks"]) / len(expected)) for k in KEYS)
    assert result["unseen"]["splits"] == ["test_new"]  # the tiny task set has no Test Comb task
    json.dumps(result)


def test_hold_moves_no_joint_target():
    taskset = TaskSet.load(tiny_taskset())
    tasks = taskset.select(GROUP, "train")
    config = baseline_env_config("hold", seed=0)
    config.episode_length, config.approach_steps = 6, None  # cross an automatic reset too
    env = BimanualEnv(taskset, 2 * len(tasks), nthread=1, config=config, tasks=tasks)
    try:
        env.reset(seed=0)
        start = env.targets.clone()
        joints = env._initial_qpos[:, env._qpos_index.numpy()]  # the scene's initial pose
        assert torch.allclose(start, torch.as_tensor(joints, dtype=torch.float32).clamp(env._low, env._high))
        actions = zero_actions(env)
        assert all(a.shape == (env.num_envs, env.action_size) and not a.any() for a in actions.values())
        for _ in range(2 * config.episode_length):
            _, targets, ctrl = env.controls(actions)
            assert torch.equal(targets, start) and (ctrl[:, env._actuators] == start.numpy()).all()
            env.step(actions)
            assert torch.equal(env.targets, start)
        moved = {"left": torch.zeros_like(actions["left"]), "right": torch.full_like(actions["right"], 0.5)}
        assert not torch.equal(env.controls(moved)[1], start)  # the check above could see a move
    finally:
        env.close()


def test_replay_baseline_follows_the_reference_motion():
    result = evaluate_baseline("replay", tiny_taskset(), group=GROUP, episodes=1, nthread=1)
    assert (result["policy"], result["algo"], result["action_mode"]) == ("baseline", "replay", "residual")
    assert [t["episodes"] for t in result["splits"]["train"]["tasks"]] == [1, 1]
    taskset = TaskSet.load(tiny_taskset())
    tasks = taskset.select(GROUP, "train")
    env = BimanualEnv(taskset, len(tasks), nthread=1, config=baseline_env_config("replay"), tasks=tasks)
    try:
        env.reset(seed=0)
        start, actions = env.targets.clone(), zero_actions(env)
        for _ in range(50):
            env.step(actions)
        assert not torch.allclose(env.targets, start)  # zero residual replays the human motion: the hands move
    finally:
        env.close()


def number(cell: str) -> str:
    """A report cell's mean, without the interval or sd after it."""
    return cell.split(" ")[0]


def test_report_shows_baseline_rows_beside_the_paper_rows(tmp_path):
    teacher = rf.teacher(tmp_path / "runs", "ippo", GROUP, {"train": [[1.0, 0.0]]}, taskset=str(tiny_taskset()))
    files = build_report([teacher, saved(hold_result(), "hold.json")], tmp_path / "report",
                         ReportOptions(rollouts=0, show_progress=False))
    by_key = {t.key: t for t in files.document.tables}
    # Table 1: only the row that ran, ours then the paper's; the baselines in their own table
    label = taskset_info(str(tiny_taskset())).label  # the teacher shares the baseline's task set: no refusal
    assert [row[:2] for row in by_key["table1"].rows] == [["BiDexHD-IPPO", f"ours: {label}, 1 task"],
                                                          ["BiDexHD-IPPO", paper_numbers.LABEL]]
    assert [number(c) for c in by_key["table1"].rows[0][2:4]] == ["50.00", "25.00"]
    baselines = {row[0]: row[1:] for row in by_key["baselines"].rows}
    assert list(baselines) == ["hold-still baseline"]  # replay was not given: no row
    hold = hold_result()["splits"]
    assert [number(c) for c in baselines["hold-still baseline"][1:3]] == [
        f"{100 * hold['train']['mean'][k]:.2f}" for k in ("r1@0.1", "r2@0.1")]
    assert baselines["hold-still baseline"][3:5] == ["--", "--"]  # the tiny task set has no Test Comb task
    assert [number(c) for c in baselines["hold-still baseline"][5:7]] == [
        f"{100 * hold['test_new']['mean'][k]:.2f}" for k in ("r1@0.1", "r2@0.1")]
    assert "subtask-hold-still-baseline" in by_key and "hold-stage1" in by_key
    assert by_key["subtask-bidexhd-ippo"].headers[-1] == FLAG_HEADER
    markdown = files.markdown.read_text()
    assert "hold-still baseline" in markdown and "Evaluations that no table below takes" not in markdown


def test_report_flags_tasks_whose_stage1_holding_still_meets(tmp_path):
    fake = {s: [rf.task_row(f"{s}{i}", GROUP, v) for i, v in enumerate(values)]
            for s, values in {"train": [0.0, 0.6], "test_comb": [], "test_new": [0.2]}.items()}
    hold = rf.evaluation("baseline", fake, algo="hold", groups=[list(GROUP)], checkpoint=None, iteration=0)
    replay = rf.evaluation("baseline", fake, algo="replay", groups=[list(GROUP)], checkpoint=None, iteration=0)
    evals = rows.evaluations(load_runs([saved(hold, "hold.json"), saved(replay, "replay.json")]))
    assert headline_table(evals, None) is None  # no Table 1 row ran
    baselines = {row[0]: row[2:] for row in baseline_table(evals, None).rows}
    assert list(baselines) == ["hold-still baseline", "replay baseline (zero residual)"]
    assert [number(c) for c in baselines["hold-still baseline"][:6]] == ["30.00", "15.00", "--", "--", "20.00", "10.00"]
    flagged = hold_flag_table(evals)
    assert [row[1:] for row in flagged.rows] == [["Train", "train1", "60.00"], ["Test New", "test_new0", "20.00"]]
    subtasks = {t.key: t for t in tables.subtask_tables(evals)}
    assert list(subtasks) == ["subtask-hold-still-baseline", "subtask-replay-baseline-zero-residual"]  # what ran
    assert subtasks["subtask-replay-baseline-zero-residual"].rows[0][-1] == "2 / 3"
    per_task = {row[0]: row[4] for row in per_task_table(evals, None).rows}
    assert per_task == {"train0": "no", "train1": "yes (60 %)", "test_new0": "yes (20 %)"}
    assert hold_flag_table(evals[1:]) is None and rows.unmatched(evals) == []


def test_cli_argument_errors_name_the_flag(tmp_path, capsys):
    out = str(tmp_path / "hold.json")
    cases = [(["--baseline", "hold", "--checkpoint", "run", "--taskset", "t.npz", "--out", out], "mutually exclusive"),
             (["--baseline", "hold", "--out", out], "--taskset"),
             (["--baseline", "hold", "--taskset", str(tiny_taskset())], "--out"),
             (["--out", out], "--checkpoint and --baseline"),
             (["--checkpoint", "run", "--group", "(pour, vessel, vessel)"], "--group"),
             (["--checkpoint", "run", "--env", "u=5"], "--env applies to --baseline only"),
             (["--baseline", "hold", "--taskset", str(tiny_taskset()), "--out", out, "--env", "reference.nope=1"],
              "reference.nope")]
    for argv, message in cases:
        assert main(["evaluate", *argv]) == 2
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1, (argv, error)
    assert main(["evaluate", "--baseline", "hold", "--taskset", str(tiny_taskset()), "--group", "(lift, a, b)",
                 "--out", out]) == 2
    assert "no valid task" in capsys.readouterr().err and not Path(out).exists()


def test_cli_without_a_group_evaluates_every_group_group_by_group(tmp_path, capsys):
    out = tmp_path / "hold.json"
    assert main(["evaluate", "--baseline", "hold", "--taskset", str(tiny_taskset()), "--episodes", "2",
                 "--nthread", "1", "--no-progress", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "hold baseline" in printed and f"wrote {out}" in printed
    every, one = json.loads(out.read_text()), hold_result(GROUP)
    assert "group" not in every and every["groups"] == [list(g) for g in TaskSet.load(tiny_taskset()).groups()]
    for split in SPLITS:  # one group: the same envs, so the same rows and means (deterministic)
        assert every["splits"][split]["tasks"] == one["splits"][split]["tasks"]
        assert every["splits"][split]["mean"] == one["splits"][split]["mean"]
    assert "task set" in every["splits"]["test_comb"]["note"]


def test_cli_env_overrides_reach_the_baseline_env(tmp_path, capsys):
    """The replay baseline with searched grasps (a two-candidate search): the JSON says so."""
    out = tmp_path / "replay.json"
    assert main(["evaluate", "--baseline", "replay", "--taskset", str(tiny_taskset()), "--episodes", "1",
                 "--nthread", "1", "--no-progress", "--out", str(out), "--env", "reference.grasp_search.enabled=true",
                 "--env", "reference.grasp_search.candidates=2", "--env", "reference.grasp_search.rounds=1"]) == 0
    capsys.readouterr()
    result = json.loads(out.read_text())
    assert result["action_mode"] == "residual+grasps"
    assert evaluate_baseline("hold", tiny_taskset(), group=GROUP, episodes=1, nthread=1)["action_mode"] == "delta"
    runs = load_runs([saved(result, "replay_grasps.json"), saved(hold_result(), "hold.json")])
    table = baseline_table([r.evaluation for r in runs], taskset_info(tiny_taskset()))
    assert [row[0] for row in table.rows] == ["hold-still baseline", "replay baseline, searched grasps"]
