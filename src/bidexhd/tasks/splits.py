"""Train / Test Comb / Test New splits within each sub-task group (paper B.2).

Tasks of a group, in sequence order: the first `train_fraction` train (groups smaller than
`min_group_size_for_test` train entirely); a test task is "comb" when its tool and its object both
appear in that group's training tasks, and "new" otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence

from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.taskset import Task


def train_count(group_size: int, config: TaskBuildConfig) -> int:
    if group_size < config.min_group_size_for_test:
        return group_size
    return min(group_size, max(1, round(config.train_fraction * group_size)))


def assign_splits(ordered_group: Sequence[Task], config: TaskBuildConfig) -> None:
    n_train = train_count(len(ordered_group), config)
    train = ordered_group[:n_train]
    seen_tools = {t.triplet[1] for t in train}
    seen_objects = {t.triplet[2] for t in train}
    for t in train:
        t.split = "train"
    for t in ordered_group[n_train:]:
        t.split = "test_comb" if t.triplet[1] in seen_tools and t.triplet[2] in seen_objects else "test_new"
