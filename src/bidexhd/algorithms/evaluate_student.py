"""Deterministic evaluation of a student (DAgger) or BC checkpoint on its category's Train, Test Comb and Test New
tasks, with the teachers' split, episode and JSON conventions (`evaluate.py`, schema there).

The students act on their point-cloud observations (the clouds drawn with the run's noise, from a generator seeded
by `seed`); their envs run the configuration the run trained in, rebuilt from the teacher config the checkpoint
carries. Each split's envs cover every task of that split in the run's groups (the category's groups that had a
teacher, for a student).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from bidexhd.algorithms.checkpoint import restore_modules
from bidexhd.algorithms.evaluate import (
    SCHEMA_VERSION,
    evaluate_splits,
    first_episode_metrics,
    policy_taskset,
    require_run_tasks,
    run_groups,
)
from bidexhd.algorithms.evaluation_config import EVALUATION
from bidexhd.algorithms.policy_kinds import POLICY_KINDS
from bidexhd.algorithms.student_policy import build_students, student_actions
from bidexhd.algorithms.student_run import group_tasks
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, without_training_aids
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.tasks.fingerprint import taskset_fingerprint
from bidexhd.tasks.taskset import SPLITS, Task, TaskSet


def load_students(payload: dict[str, Any]) -> tuple[Any, torch.nn.ModuleDict]:
    """(the run's config, both sides' policies in eval mode) from a student or BC checkpoint."""
    config = POLICY_KINDS[payload["policy"]].config_class().from_dict(payload["config"])
    students = build_students(PROPRIO_SIZE + 3 * config.k_future, config.num_points, config.hidden_sizes,
                              config.activation)
    restore_modules({side: {"policy": students[side]} for side in students}, payload["modules"])
    return config, students.eval()


def student_env_config(payload: dict[str, Any], seed: int) -> EnvConfig:
    """The env a student or BC checkpoint is evaluated in: its teachers' (or BC's recipe), without their training
    aids (physics assist, reference-state starts), its reset noise seeded by `seed`."""
    return without_training_aids(TeacherConfig.from_dict(payload["teacher_config"]).env_config(), seed=seed)


def evaluate_student(path: Path, payload: dict[str, Any], *, taskset: str | Path | None = None,
                     episodes: int = EVALUATION.episodes, nthread: int | None = EVALUATION.nthread,
                     seed: int = EVALUATION.seed, show_progress: bool = False) -> dict[str, Any]:
    kind = payload["policy"]
    config, students = load_students(payload)
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    env_config = student_env_config(payload, seed)
    taskset_path = str(taskset or policy_taskset(payload))
    loaded = TaskSet.load(taskset_path)
    groups = run_groups(payload)
    require_run_tasks(path, payload, loaded, taskset_path, groups)

    def run_split(tasks: list[Task]) -> dict[str, Tensor]:
        env = BimanualEnv(loaded, len(tasks) * episodes, nthread=nthread, config=env_config, tasks=tasks)
        try:
            observer = StudentObservations(env, config.k_future, config.num_points, config.point_noise, seed)
            return first_episode_metrics(env, lambda _: student_actions(students, observer.observe()), seed,
                                         show_progress)
        finally:
            env.close()

    splits, unseen = evaluate_splits({s: group_tasks(loaded, groups, s) for s in SPLITS}, run_split,
                                     env_config.thresholds, episodes, f"category '{config.category}' ({groups})")
    algo = ({"algo": "dagger", "teacher_algo": "+".join(payload["teacher_algos"])} if kind == "student"
            else {"algo": "bc"})
    return {"schema_version": SCHEMA_VERSION, "policy": kind, "checkpoint": str(path),
            "iteration": payload["iteration"], "env_steps": payload["env_steps"], "category": config.category,
            "groups": [list(g) for g in groups], "k_future": config.k_future, **algo, "taskset": taskset_path,
            "taskset_fingerprint": taskset_fingerprint(taskset_path),
            "thresholds": list(env_config.thresholds), "episodes_per_task": episodes, "deterministic": True,
            "splits": splits, "unseen": unseen}
