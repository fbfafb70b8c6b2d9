"""DAgger students: a scripted teacher's actions are learnt, real teachers label per group, runs resume."""

from __future__ import annotations

import functools
import json
import re
import tempfile
from pathlib import Path

import pytest
import torch

from bidexhd.algorithms.checkpoint import latest_checkpoint
from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.teacher_pool import TeacherPool, check_compatible, load_teacher_runs
from bidexhd.algorithms.train_student import resume_student_config, train_student
from bidexhd.algorithms.train_teacher import train_teacher
from bidexhd.cli.main import main
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import TaskSet
from factories import read_metrics_rows
from test_train_teacher import tiny_config, tiny_taskset_file


@functools.cache
def teacher_run(algo: str = "ippo", episode_length: int = 12) -> str:
    run = Path(tempfile.mkdtemp(prefix=f"bidexhd-teacher-{algo}-")) / "run"
    config = tiny_config(algo=algo, iterations=1,
                         env_overrides={"episode_length": episode_length, "approach_steps": None})
    train_teacher(config, run, show_progress=False)
    return str(run)


def student_config(**changes) -> StudentConfig:
    base = dict(category="pour", teachers=(teacher_run(),), taskset=str(tiny_taskset_file()), num_envs=2, nthread=1,
                iterations=2, num_points=32, hidden_sizes=(64, 64), checkpoint_interval=1)
    return StudentConfig(**{**base, **changes})


def scripted_label(self, obs):
    """An expert that pushes every joint back toward the middle of its range: a function of what the student sees."""
    return {side: (-0.8 * o[:, :22]).clamp(-1.0, 1.0) for side, o in obs.items()}


@pytest.mark.slow
def test_dagger_drives_the_students_action_error_down(tmp_path, monkeypatch):
    monkeypatch.setattr(TeacherPool, "label", scripted_label)
    result = train_student(student_config(iterations=30, learning_rate=1e-3, checkpoint_interval=0), tmp_path,
                           show_progress=False)
    errors = [float(r["action_mse"]) for r in read_metrics_rows(tmp_path)]
    assert len(errors) == 30 and result.iteration == 30
    assert sum(errors[-5:]) / 5 < 0.3 * sum(errors[:3]) / 3, errors


def test_student_run_writes_the_teacher_layout_and_resumes(tmp_path):
    result = train_student(student_config(iterations=2), tmp_path, show_progress=False)
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.pt")) == ["iter_0000001.pt", "iter_0000002.pt"]
    payload = torch.load(result.checkpoint, weights_only=True)
    assert payload["policy"] == "student" and payload["groups"] == [("pour", "vessel", "vessel")]
    assert {"left", "right", "learner"} <= set(payload["modules"])
    rows = read_metrics_rows(tmp_path)
    assert {"r1@0.05", "r2@0.1", "mean_reward", "fps", "action_mse", "expert_share"} <= set(rows[0])
    assert [r["iteration"] for r in rows] == ["1", "2"]
    assert (tmp_path / "config.json").exists() and list((tmp_path / "tensorboard").iterdir())
    with pytest.raises(ValueError, match="already holds checkpoints"):
        train_student(student_config(iterations=2), tmp_path, show_progress=False)
    with pytest.raises(ValueError, match="k_future"):
        train_student(student_config(iterations=3, k_future=0), tmp_path, resume=True, show_progress=False)
    more = train_student(resume_student_config(tmp_path, iterations=3), tmp_path, resume=True, show_progress=False)
    assert more.iteration == 3 and more.env_steps == 3 * 2 * 8
    assert [r["iteration"] for r in read_metrics_rows(tmp_path)] == ["1", "2", "3"]
    first = torch.load(tmp_path / "checkpoints" / "iter_0000001.pt", weights_only=True)["modules"]["left"]["policy"]
    last = torch.load(latest_checkpoint(tmp_path), weights_only=True)["modules"]["left"]["policy"]
    assert not torch.equal(first["mean.weight"], last["mean.weight"]) and last["norm.count"] > first["norm.count"]


@pytest.mark.parametrize("algo", ["ippo", "ppo"])
def test_teachers_label_per_hand_or_on_both_hands(algo):
    runs = load_teacher_runs([teacher_run(algo)])
    env = BimanualEnv(TaskSet.load(tiny_taskset_file()), 2, nthread=1, config=runs[0].config.env_config())
    try:
        obs, _ = env.reset(seed=0)
        pool = TeacherPool(runs, env)
        labels = pool.label(obs)
        assert labels["left"].shape == labels["right"].shape == (2, 22)
        changed = pool.label({"left": obs["left"], "right": obs["right"] + 1.0})
        # IPPO's left hand never sees the right observation; the centralised PPO teacher does
        assert torch.equal(changed["left"], labels["left"]) == (algo == "ippo")
        assert not torch.equal(changed["right"], labels["right"])
    finally:
        env.close()


def test_teachers_must_share_the_env_configuration_and_one_group_each(tmp_path):
    short = load_teacher_runs([teacher_run()])[0]
    longer = load_teacher_runs([teacher_run("ippo", 20)])[0]
    with pytest.raises(ValueError, match="teaches group"):
        check_compatible([short, longer])
    longer.config.group = ("pour", "vessel", "figure")
    with pytest.raises(ValueError, match=re.escape(longer.run_dir) + ": env configuration differs .*episode_length"):
        check_compatible([short, longer])
    with pytest.raises(ValueError, match="no tasks of category 'lift'"):
        train_student(student_config(category="lift"), tmp_path, show_progress=False)


def test_cli_trains_a_student_and_evaluate_accepts_it_writing_next_to_the_run(tmp_path):
    run = tmp_path / "student"
    assert main(["train", "student", "--category", "pour", "--teachers", teacher_run(), "--taskset",
                 str(tiny_taskset_file()), "--k-future", "2", "--num-points", "32", "--net", "tiny", "--num-envs", "2",
                 "--iterations", "1", "--nthread", "1", "--out", str(run), "--no-progress"]) == 0
    assert main(["evaluate", "--checkpoint", str(run), "--episodes", "1", "--nthread", "1"]) == 0
    result = json.loads((run / "evaluation.json").read_text())
    assert result["policy"] == "student" and result["algo"] == "dagger" and result["teacher_algo"] == "ippo"
    assert result["category"] == "pour" and result["groups"] == [["pour", "vessel", "vessel"]]
    assert result["k_future"] == 2 and result["iteration"] == 1
    taskset = TaskSet.load(tiny_taskset_file())
    for split, entry in result["splits"].items():
        assert [t["task_id"] for t in entry["tasks"]] == [t.task_id for t in taskset.select(split=split)]
        assert all(t["group"] == ["pour", "vessel", "vessel"] and 0 <= t["r2@0.1"] <= 1 for t in entry["tasks"])
    again = evaluate_checkpoint(run, episodes=1, nthread=1)
    assert again["splits"] == result["splits"]  # deterministic, point sampling included


def test_teacher_evaluations_are_marked_as_teachers():
    result = evaluate_checkpoint(teacher_run(), episodes=1, nthread=1)
    assert result["policy"] == "teacher" and result["algo"] == "ippo"
    assert result["group"] == ["pour", "vessel", "vessel"]
    assert all(row["group"] == result["group"] for split in result["splits"].values() for row in split["tasks"])
