"""What DAgger students and the BC baseline share beyond their config: the category's sub-task groups and tasks,
and what their checkpoints hold (per side the policy with its observation normaliser, plus the optimiser)."""

from __future__ import annotations

from pathlib import Path

import torch

from bidexhd.tasks.taskset import Task, TaskSet


def checkpoint_modules(students: torch.nn.ModuleDict, optimizer: torch.optim.Optimizer) -> dict[str, dict]:
    return {**{side: {"policy": policy} for side, policy in students.items()}, "learner": {"optimizer": optimizer}}


def category_groups(taskset: TaskSet, category: str, taskset_path: str | Path) -> list[tuple[str, str, str]]:
    """The sub-task groups of a category (verb), sorted; an error naming the task set if it has none."""
    groups = sorted({tuple(t.group) for t in taskset.tasks if t.category == category})
    if not groups:
        categories = sorted({t.category for t in taskset.tasks})
        raise ValueError(f"{taskset_path}: no tasks of category '{category}' (categories: {', '.join(categories)})")
    return groups


def group_tasks(taskset: TaskSet, groups: list[tuple[str, str, str]], split: str) -> list[Task]:
    return [t for g in groups for t in taskset.select(g, split)]
