"""Task content digests: checkpoints remember the versions of the tasks they trained on, and refuse others."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bidexhd.algorithms.checkpoint import latest_checkpoint, load_checkpoint
from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
from bidexhd.algorithms.teacher_pool import TeacherPool, load_teacher_runs
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.fingerprint import task_digests
from bidexhd.tasks.taskset import TaskSet
from test_dagger import teacher_run
from test_train_teacher import tiny_taskset_file


def test_a_digest_follows_the_tasks_content_not_its_split():
    taskset = TaskSet.load(tiny_taskset_file())
    before = task_digests(taskset, taskset.tasks)
    assert task_digests(TaskSet.load(tiny_taskset_file()), taskset.tasks) == before
    first, second = taskset.tasks[:2]
    first.split, first.valid = "test_new", False
    first.reference += 1
    second.trajectory["tool_pos"] = second.trajectory["tool_pos"] + np.float32(1e-3)
    after = task_digests(taskset, taskset.tasks)
    changed = {task_id for task_id in before if after[task_id] != before[task_id]}
    assert changed == {first.task_id, second.task_id}
    first.reference -= 1
    assert task_digests(taskset, [first]) == {first.task_id: before[first.task_id]}


def test_a_teacher_refuses_another_version_of_its_tasks(tmp_path):
    run = teacher_run()
    payload = load_checkpoint(latest_checkpoint(run))
    taskset = TaskSet.load(tiny_taskset_file())
    trained = payload["tasks"]
    assert sorted(payload["task_digests"]) == sorted(trained)
    config_json = json.loads((latest_checkpoint(run).parent.parent / "config.json").read_text())
    assert config_json["task_digests"] == payload["task_digests"]
    # the same tasks in another split: content unchanged, so the teacher still evaluates there
    moved = TaskSet.load(tiny_taskset_file())
    for task in moved.tasks:
        if task.task_id not in trained and task.valid:
            task.split = "train" if task.split != "train" else "test_new"
    moved_file = moved.save(tmp_path / "moved.npz")
    assert evaluate_checkpoint(run, taskset=moved_file, episodes=1, nthread=1)["policy"] == "teacher"
    rebuilt = TaskSet.load(tiny_taskset_file())
    changed = rebuilt.task(trained[0])
    changed.reference += 1
    changed_file = rebuilt.save(tmp_path / "rebuilt.npz")
    message = re.escape(f"1 of its Train tasks ({trained[0]}) differ from the versions it trained on")
    with pytest.raises(ValueError, match=message):
        evaluate_checkpoint(run, taskset=changed_file, episodes=1, nthread=1)
    runs = load_teacher_runs([run])
    env = BimanualEnv(TaskSet.load(changed_file), 2, nthread=1, config=runs[0].config.env_config(),
                      tasks=[changed])
    try:
        with pytest.raises(ValueError, match=re.escape(run) + ": " + message):
            TeacherPool(runs, env)
    finally:
        env.close()
    assert taskset.task(trained[0]).reference == changed.reference - 1
