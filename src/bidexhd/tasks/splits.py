"""Train / Test Comb / Test New splits within each sub-task group (paper B.2).

Splits are taken over the *valid* tasks only: a task that replay validation marks invalid is not a task
of the task suite (the paper splits the tasks that survive its filters), so it is in no split
(`split == EXCLUDED`) and does not count toward any group's size or training instances.

Valid tasks of a group, in sequence order: the first `train_fraction` train (groups smaller than
`min_group_size_for_test` train entirely). A test task is "comb" when its tool *instance* occurs as the
tool of one of that group's training tasks and its object instance as the object of one, and "new"
otherwise. An instance is the mesh id (`Task.tool_mesh` / `Task.object_mesh`: `taco:<id>`,
`procedural:<name>`, `grab:<name>`), not the category name of the triplet: TACO and procedural
triplets name categories ("brush"), which every task of a group shares.
"""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.taskset import EXCLUDED, Task, TaskSet


def train_count(group_size: int, config: TaskBuildConfig) -> int:
    if group_size < config.min_group_size_for_test:
        return group_size
    return min(group_size, max(1, round(config.train_fraction * group_size)))


def assign_splits(ordered_group: Sequence[Task], config: TaskBuildConfig) -> None:
    """Split the valid tasks of one group, given in sequence order."""
    n_train = train_count(len(ordered_group), config)
    train = ordered_group[:n_train]
    seen_tools = {t.tool_mesh for t in train}
    seen_objects = {t.object_mesh for t in train}
    for t in train:
        t.split = "train"
    for t in ordered_group[n_train:]:
        t.split = "test_comb" if t.tool_mesh in seen_tools and t.object_mesh in seen_objects else "test_new"


def assign_all_splits(tasks: Sequence[Task], config: TaskBuildConfig) -> dict[str, tuple[str, str]]:
    """Split every group over its valid tasks (each group's tasks in sequence order within `tasks`);
    invalid tasks get `EXCLUDED`. Returns {task id: (old split, new split)} for the tasks that changed."""
    before = {t.task_id: t.split for t in tasks}
    valid = [t for t in tasks if t.valid]
    for t in tasks:
        if not t.valid:
            t.split = EXCLUDED
    for group in sorted({t.group for t in valid}):
        assign_splits([t for t in valid if t.group == group], config)
    return {t.task_id: (before[t.task_id], t.split) for t in tasks if t.split != before[t.task_id]}


def reassign_splits(taskset: TaskSet) -> dict[str, tuple[str, str]]:
    """Recompute the splits of a task set after its validity marks changed (e.g. by replay validation),
    with the split rules of the config it was built with; returns the changes as `assign_all_splits`."""
    return assign_all_splits(taskset.tasks, TaskBuildConfig.from_dict(taskset.config))
