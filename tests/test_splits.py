import numpy as np

from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.splits import assign_splits, train_count
from bidexhd.tasks.taskset import Task


def task(tool, obj, i):
    return Task(task_id=f"t{i}", triplet=("pour", tool, obj), group=("pour", "vessel", "vessel"), split="",
                source="x", sequence=f"s{i}", fps=30.0, tool_mesh="", object_mesh="", reference=0, end=10,
                reference_rule="", offset=np.zeros(3), trajectory={}, centres={})


def test_train_counts_follow_the_80_20_rule():
    config = TaskBuildConfig()
    assert [train_count(n, config) for n in (1, 4, 5, 6, 8, 9, 10, 34)] == [1, 4, 4, 5, 6, 7, 8, 27]


def test_comb_versus_new():
    tasks = [task("cup", "mug", 0), task("teapot", "mug", 1), task("cup", "bowl", 2), task("teapot", "bowl", 3),
             task("cup", "plate", 4), task("teapot", "plate", 5), task("teapot", "cup", 6), task("jug", "mug", 7),
             task("cup", "mug", 8), task("cup", "mug", 9)]
    assign_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks] == ["train"] * 8 + ["test_comb", "test_comb"]
    tasks = [*tasks[:7], tasks[8], tasks[7], tasks[9]]  # the new tool now falls into the test part
    assign_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks[8:]] == ["test_new", "test_comb"]
