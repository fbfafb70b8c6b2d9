"""`bidexhd tasks validate` recomputes the splits over the tasks that pass replay validation."""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import test_retarget as shared
from bidexhd.cli.main import main
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.splits import assign_all_splits
from bidexhd.tasks.taskset import EXCLUDED, TaskSet

small_taskset, task = shared.small_taskset, shared.task  # shared fixtures


def test_a_tool_only_an_invalid_train_task_holds_makes_the_test_task_new(small_taskset, task, tmp_path, capsys):
    # One group of 6 copies of a valid task, in sequence order t0..t5: 5 Train, 1 test. Only t3 (Train) and
    # t5 (test) use a second tool instance, "jug"; t3's right palm target is out of reach.
    jug = replace(small_taskset.assets[task.tool_mesh], mesh_id="synthetic:jug")
    tasks = []
    for i in range(6):
        t = copy.copy(task)
        t.task_id, t.sequence = f"t{i}", f"s{i}"
        if i in (3, 5):
            t.tool_mesh = jug.mesh_id
        tasks.append(t)
    tasks[3].trajectory = {**task.trajectory, "right_palm_pos": task.trajectory["right_palm_pos"] + [1.0, 0, 0]}
    assign_all_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks] == ["train"] * 5 + ["test_comb"]
    path = tmp_path / "tasks.npz"
    TaskSet("t", tasks, {**small_taskset.assets, jug.mesh_id: jug}, TaskBuildConfig().to_dict()).save(path)

    assert main(["tasks", "validate", str(path), "--task", "t3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] == 0
    assert out["split_changes"] == {"t3": ["train", EXCLUDED], "t5": ["test_comb", "test_new"]}
    assert out["splits"] == {"train": 4, "test_comb": 0, "test_new": 1, EXCLUDED: 1}
    marked = TaskSet.load(path)
    assert [t.split for t in marked.tasks] == ["train"] * 3 + [EXCLUDED, "train", "test_new"]
    assert [t.task_id for t in marked.select(split="test_new")] == ["t5"]
    assert [t.task_id for t in marked.select(split="train", valid_only=False)] == ["t0", "t1", "t2", "t4"]
    assert not marked.task("t3").valid and not marked.select(split="test_comb", valid_only=False)
