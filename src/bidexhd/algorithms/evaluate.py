"""Deterministic evaluation of a teacher checkpoint on its group's Train, Test Comb and Test New tasks.

Each split gets its own env batch of M tasks × `episodes` envs (env i → task i mod M) and runs the policy's
mean actions until every env has finished one episode; only that first episode counts, so each task has
exactly `episodes` episodes. Reported averages are unweighted means over tasks (the paper's convention).

JSON schema (`schema_version` 1):

    {"schema_version": 1, "checkpoint": str, "iteration": int, "env_steps": int,
     "group": [verb, tool, object], "algo": str, "ablation": str, "taskset": str,
     "thresholds": [0.05, 0.075, 0.1], "episodes_per_task": int, "deterministic": true,
     "splits": {"train" | "test_comb" | "test_new":
                  {"empty": bool, "num_tasks": int,
                   "tasks": [{"task_id": str, "triplet": [..], "episodes": int, "r1@0.05": float, "r2@0.05": ...}],
                   "mean": {"r1@0.05": float, ...} | null,           # null when the split is empty
                   "note": str}},                                    # only when empty
     "unseen": {"splits": [...], "mean": {...}} | null}              # mean of the non-empty test splits' means
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from bidexhd.algorithms.agents import build_teacher
from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint, restore_modules
from bidexhd.algorithms.run_log import metric_keys
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import SPLITS, Task, TaskSet

SCHEMA_VERSION = 1


def evaluate_checkpoint(checkpoint: str | Path, *, taskset: str | Path | None = None, episodes: int = 4,
                        nthread: int | None = None, seed: int = 0) -> dict[str, Any]:
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    path = resolve_checkpoint(checkpoint)
    payload = load_checkpoint(path)
    config = TeacherConfig.from_dict(payload["config"])
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    taskset_path = str(taskset or config.taskset)
    loaded = TaskSet.load(taskset_path)
    tasks_by_split = {split: loaded.select(config.group, split) for split in SPLITS}
    thresholds = config.env_config().thresholds
    splits = {}
    for split, tasks in tasks_by_split.items():
        if not tasks:
            splits[split] = {"empty": True, "num_tasks": 0, "tasks": [], "mean": None,
                             "note": f"group {list(config.group)} has no {split} tasks in this task set"}
            continue
        per_env = run_split(config, payload["modules"], loaded, tasks, episodes, nthread, seed)
        rows = [{"task_id": t.task_id, "triplet": list(t.triplet), "episodes": episodes,
                 **{k: float(v[j::len(tasks)].mean()) for k, v in per_env.items()}} for j, t in enumerate(tasks)]
        keys = metric_keys(thresholds)
        splits[split] = {"empty": False, "num_tasks": len(tasks), "tasks": rows,
                         "mean": {k: sum(r[k] for r in rows) / len(rows) for k in keys}}
    tests = [s for s in ("test_comb", "test_new") if not splits[s]["empty"]]
    unseen = ({"splits": tests, "mean": {k: sum(splits[s]["mean"][k] for s in tests) / len(tests)
                                         for k in metric_keys(thresholds)}} if tests else None)
    return {"schema_version": SCHEMA_VERSION, "checkpoint": str(path), "iteration": payload["iteration"],
            "env_steps": payload["env_steps"], "group": list(config.group), "algo": config.algo,
            "ablation": config.ablation, "taskset": taskset_path, "thresholds": list(thresholds),
            "episodes_per_task": episodes, "deterministic": True, "splits": splits, "unseen": unseen}


def run_split(config: TeacherConfig, modules: dict, taskset: TaskSet, tasks: list[Task], episodes: int,
              nthread: int | None, seed: int) -> dict[str, torch.Tensor]:
    """First-episode r1/r2 of M × episodes envs, {key: (N,) tensor}; env i ran tasks[i mod M]."""
    env_config = config.env_config()
    env_config.seed = seed
    env = BimanualEnv(taskset, len(tasks) * episodes, nthread=nthread, config=env_config, tasks=tasks,
                      device=config.device)
    try:
        teacher = build_teacher(config, env, memory=False)
        restore_modules(teacher.modules, modules)
        teacher.agent.enable_training_mode(False, apply_to_models=True)
        n, keys = env.num_envs, metric_keys(env_config.thresholds)
        result = {k: torch.full((n,), math.nan) for k in keys}
        finished = torch.zeros(n, dtype=torch.bool)
        obs, _ = teacher.env.reset(seed=seed)
        states = teacher.env.state()
        # an episode lasts at most episode_length steps, so every env is done by then; the margin is for safety
        for step in range(2 * env_config.episode_length + 2):
            with torch.no_grad():
                _, outputs = teacher.agent.act(obs, states, timestep=step, timesteps=0)
                obs, _, terminated, truncated, info = teacher.env.step(teacher.env.mean_actions(outputs))
            states = teacher.env.state()
            if "episode" in info:
                done = _flags(terminated) | _flags(truncated)
                ids = torch.nonzero(done).flatten()  # the order BimanualEnv reports finished envs in
                first = ~finished[ids]
                for k in keys:
                    result[k][ids[first]] = info["episode"][k][first].float()
                finished[ids] = True
            if finished.all():
                return result
        raise RuntimeError(f"{int((~finished).sum())} envs never finished an episode")
    finally:
        env.close()


def _flags(x: dict[str, torch.Tensor] | torch.Tensor) -> torch.Tensor:
    return (x["left"] if isinstance(x, dict) else x).flatten().to(torch.bool)
