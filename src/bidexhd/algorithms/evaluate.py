"""Deterministic evaluation of a checkpoint (teacher, student or BC) on Train, Test Comb and Test New tasks.

Each split gets its own env batch of M tasks × `episodes` envs (env i → task i mod M) and runs the policy's
mean actions until every env has finished one episode; only that first episode counts, so each task has
exactly `episodes` episodes. Reported averages are unweighted means over tasks (the paper's convention).
A teacher is evaluated on its group's tasks, a student or BC policy on its category's groups
(`evaluate_student.py`); `policy_kinds.evaluate_checkpoint` picks by the checkpoint's kind. The split,
episode and JSON code below is shared.

JSON schema (`schema_version` 1):

    {"schema_version": 1, "policy": "teacher" | "student" | "bc", "checkpoint": str, "iteration": int,
     "env_steps": int, "taskset": str, "taskset_fingerprint": str,     # hex SHA-256 of the task set's manifest
     "thresholds": [0.05, 0.075, 0.1], "episodes_per_task": int, "deterministic": true,
     teacher: "group": [verb, tool, object], "algo": "ippo" | "ppo" | "mappo", "ablation": str,
     student: "category": str, "groups": [[verb, tool, object], ...], "k_future": int, "teacher_algo": str,
              "algo": "dagger",
     bc:      "category": str, "groups": [...], "k_future": int, "algo": "bc",
     "splits": {"train" | "test_comb" | "test_new":
                  {"empty": bool, "num_tasks": int,
                   "tasks": [{"task_id": str, "triplet": [..], "group": [..], "episodes": int,
                              "r1@0.05": float, "r2@0.05": ...,
                              "episodes_values": {"r1@0.05": [float, ...], ...}}],   # one value per episode
                   "mean": {"r1@0.05": float, ...} | null,           # null when the split is empty
                   "note": str}},                                    # only when empty
     "unseen": {"splits": [...], "mean": {...}} | null,              # mean of the non-empty test splits' means
     "machine": {"commit": str | null, "dirty": bool | null, "cpu": str, "versions": {...}, ...}}
                                                  # where it ran: `utils/provenance.py` (written by write_evaluation)

Files written before the "policy" key existed are teacher evaluations; files written before
"taskset_fingerprint" (`tasks/fingerprint.py`) existed lack it, and those before session 23 lack "machine".

A checkpoint is evaluated only on a task set that holds the tasks it trained on (`require_run_tasks`): on
another one its splits would come out empty, or hold other tasks under the run's name.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from tqdm import tqdm

from bidexhd.algorithms.evaluation_config import EVALUATION
from bidexhd.algorithms.evaluation_file import run_directory
from bidexhd.algorithms.run_log import metric_keys
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.algorithms.teacher_pool import TeacherPool, TeacherRun
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import action_label, without_training_aids
from bidexhd.tasks.fingerprint import require_same_tasks, taskset_fingerprint
from bidexhd.tasks.taskset import SPLITS, Task, TaskSet

SCHEMA_VERSION = 1
Policy = Callable[[dict[str, Tensor]], dict[str, Tensor]]


def evaluate_teacher(path: Path, payload: dict[str, Any], *, taskset: str | Path | None = None,
                     episodes: int = EVALUATION.episodes, nthread: int | None = EVALUATION.nthread,
                     seed: int = EVALUATION.seed, show_progress: bool = False) -> dict[str, Any]:
    """The evaluation of a teacher checkpoint (`policy_kinds.evaluate_checkpoint` reads and dispatches it)."""
    config = TeacherConfig.from_dict(payload["config"])
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    taskset_path = str(taskset or policy_taskset(payload))
    loaded = TaskSet.load(taskset_path)
    require_run_tasks(path, payload, loaded, taskset_path, [tuple(config.group)])
    env_config = without_training_aids(config.env_config())  # the task's true initial state and physics, always
    run = TeacherRun.from_checkpoint(str(path), path, payload)

    def run_split(tasks: list[Task]) -> dict[str, Tensor]:
        env_config.seed = seed
        env = BimanualEnv(loaded, len(tasks) * episodes, nthread=nthread, config=env_config, tasks=tasks,
                          device=config.device)
        try:
            return first_episode_metrics(env, TeacherPool([run], env).label, seed, show_progress)
        finally:
            env.close()

    splits, unseen = evaluate_splits({s: loaded.select(config.group, s) for s in SPLITS}, run_split,
                                     env_config.thresholds, episodes, f"group {list(config.group)}")
    return {"schema_version": SCHEMA_VERSION, "policy": "teacher", "checkpoint": str(path),
            "iteration": payload["iteration"], "env_steps": payload["env_steps"], "group": list(config.group),
            "algo": config.algo, "ablation": config.ablation, "action_mode": action_label(env_config),
            "tracking_f": env_config.f, "taskset": taskset_path,
            "taskset_fingerprint": taskset_fingerprint(taskset_path),
            "thresholds": list(env_config.thresholds), "episodes_per_task": episodes, "deterministic": True,
            "splits": splits, "unseen": unseen}


def policy_taskset(payload: dict[str, Any]) -> str:
    """The task set a checkpoint trained on (a student's own None: its teachers')."""
    return payload["config"].get("taskset") or payload.get("teacher_config", {}).get("taskset")


def run_groups(payload: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The groups a checkpoint is evaluated on: a teacher's one, a student's or BC policy's ("groups")."""
    if payload.get("policy", "teacher") == "teacher":
        return [tuple(payload["config"]["group"])]
    return [tuple(g) for g in payload["groups"]]


def require_run_tasks(path: Path, payload: dict[str, Any], loaded: TaskSet, taskset_path: str,
                      groups: list[tuple[str, str, str]]) -> None:
    """ValueError unless `loaded` holds (as valid tasks of the run's groups) every task the run trained on, in the
    version it trained on.

    Checkpoints list their tasks ("tasks") and their content digests ("task_digests", `tasks/fingerprint.py`);
    older ones: the run directory's config.json, or no digests. Without a list, the task set must at least hold a
    task of the run's groups."""
    candidates = [t for g in groups for t in loaded.select(g)]
    present = {t.task_id for t in candidates}
    trained = payload.get("tasks")
    config_file = run_directory(path) / "config.json"
    if trained is None and config_file.exists():
        trained = json.loads(config_file.read_text()).get("tasks")
    if trained is None:
        missing, what = ([] if present else groups), "any task of the groups"
    else:
        missing = [t for t in trained if t not in present]
        what = f"{len(missing)} of the {len(trained)} tasks"
    if missing:
        listed = ", ".join(map(str, missing[:3])) + (", …" if len(missing) > 3 else "")
        raise ValueError(f"{taskset_path}: lacks {what} checkpoint {path} trained on ({listed}); it trained on "
                         f"{policy_taskset(payload)}: evaluate on that task set or one holding these tasks")
    require_same_tasks(str(path), payload.get("task_digests"), loaded, candidates, policy_taskset(payload))


def evaluate_splits(tasks_by_split: dict[str, list[Task]], run_split: Callable[[list[Task]], dict[str, Tensor]],
                    thresholds, episodes: int, scope: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """(per-split entries, unseen summary) of the JSON; `run_split(tasks)` gives first-episode metrics per env."""
    keys, splits = metric_keys(thresholds), {}
    for split, tasks in tasks_by_split.items():
        if not tasks:
            splits[split] = {"empty": True, "num_tasks": 0, "tasks": [], "mean": None,
                             "note": f"{scope} has no {split} tasks in this task set"}
            continue
        per_env = run_split(tasks)
        rows = [{"task_id": t.task_id, "triplet": list(t.triplet), "group": list(t.group), "episodes": episodes,
                 **{k: float(v[j::len(tasks)].mean()) for k, v in per_env.items()},
                 # per episode (rounded to 1e-6) for intervals; files written before this key lack it
                 "episodes_values": {k: [round(float(x), 6) for x in v[j::len(tasks)].tolist()]
                                     for k, v in per_env.items()}} for j, t in enumerate(tasks)]
        splits[split] = {"empty": False, "num_tasks": len(tasks), "tasks": rows,
                         "mean": {k: sum(r[k] for r in rows) / len(rows) for k in keys}}
    tests = [s for s in ("test_comb", "test_new") if not splits[s]["empty"]]
    unseen = ({"splits": tests, "mean": {k: sum(splits[s]["mean"][k] for s in tests) / len(tests) for k in keys}}
              if tests else None)
    return splits, unseen


def first_episode_metrics(env: BimanualEnv, policy: Policy, seed: int,
                          show_progress: bool = False) -> dict[str, Tensor]:
    """Run `policy` (teacher observations -> actions per side) until every env has finished an episode; the
    first episode's r1/r2 of each env, {key: (N,) tensor}. The progress bar counts the envs done."""
    n, keys = env.num_envs, metric_keys(env.config.thresholds)
    result = {k: torch.full((n,), math.nan) for k in keys}
    finished = torch.zeros(n, dtype=torch.bool)
    obs, _ = env.reset(seed=seed)
    with tqdm(total=n, desc="evaluating", unit="env", leave=False, disable=not show_progress) as bar:
        # an episode lasts at most episode_length steps, so every env is done by then; the margin is for safety
        for _ in range(2 * env.max_episode_length + 2):
            with torch.no_grad():
                obs, _, terminated, truncated, info = env.step(policy(obs))
            if "episode" in info:
                ids = torch.nonzero((terminated["left"] | truncated["left"]).flatten()).flatten()  # reported order
                first = ~finished[ids]
                for k in keys:
                    result[k][ids[first]] = info["episode"][k][first].float()
                finished[ids] = True
                bar.update(int(finished.sum()) - bar.n)
            if finished.all():
                return result
    raise RuntimeError(f"{int((~finished).sum())} envs never finished an episode")
