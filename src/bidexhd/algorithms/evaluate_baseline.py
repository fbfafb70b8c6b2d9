"""Baseline policies that learn nothing, evaluated like a checkpoint: what r1/r2 a task gives away for free.

- hold: zero *delta* actions (`EnvConfig(action_mode="delta")`): every joint target stays at the initial pose,
  so the hands hold still and the objects rest where the reset put them.
- replay: zero *residual* actions (`EnvConfig(action_mode="residual")`, joint target = the retargeted reference
  hand trajectory at t + scale · action): the hands replay the human motion open-loop.

The envs are the ones `evaluate_checkpoint` builds: the task set's tasks from their true initial state (the normal
reset, object noise seeded by `seed`), `episodes` envs per task, every env one full episode, only the first counts
(`evaluate.first_episode_metrics`), split entries and means from `evaluate.evaluate_splits`. The environment is
`EnvConfig()`'s defaults (the paper's) unless a base `env_config` is given; only its action mode and seed are set
(and residual mode's random reference starts switched off).

Groups: with `group`, only that group's tasks. Without it, every group of the task set that has a valid task,
one env batch per group and split, so a group's rows are exactly those a `group=` evaluation of it gives (same
envs, same reset noise); the split entries then hold every group's rows (each row names its group, as in a
student's JSON) and their "mean" is over all of them (the report averages per group first).

JSON (the schema of `evaluate.py`, `schema_version` 1), with

    "policy": "baseline", "algo": "hold" | "replay", "checkpoint": null, "iteration": 0, "env_steps": 0,
    "groups": [[verb, tool, object], ...],     # always: the evaluated groups (sorted without `group`)
    "group": [verb, tool, object],             # only when one group was asked for
    "action_mode": "delta" | "residual"
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from bidexhd.algorithms.evaluate import SCHEMA_VERSION, evaluate_splits, first_episode_metrics
from bidexhd.algorithms.evaluation_config import EVALUATION
from bidexhd.algorithms.run_log import metric_keys
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, action_label, without_training_aids
from bidexhd.tasks.fingerprint import taskset_fingerprint
from bidexhd.tasks.taskset import SPLITS, Task, TaskSet

Group = tuple[str, str, str]
ACTION_MODES = {"hold": "delta", "replay": "residual"}
"""Baseline name → the EnvConfig action mode in which its zero action means what the baseline does."""


def baseline_env_config(baseline: str, seed: int = 0, base: EnvConfig | None = None) -> EnvConfig:
    if baseline not in ACTION_MODES:
        raise ValueError(f"baseline '{baseline}' is not one of {', '.join(ACTION_MODES)}")
    return without_training_aids(base or EnvConfig(), action_mode=ACTION_MODES[baseline], seed=seed)


def zero_actions(env: BimanualEnv) -> dict[str, Tensor]:
    """The baseline policy's actions for every observation: zeros (num_envs, action_size) per side."""
    return {side: torch.zeros(env.num_envs, env.action_size, device=env.device) for side in env.possible_agents}


def evaluate_baseline(baseline: str, taskset: str | Path, *, group: Group | None = None,
                      episodes: int = EVALUATION.episodes, nthread: int | None = EVALUATION.nthread,
                      seed: int = EVALUATION.seed, env_config: EnvConfig | None = None,
                      show_progress: bool = False) -> dict[str, Any]:
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    config = baseline_env_config(baseline, seed, env_config)
    loaded = TaskSet.load(taskset)
    available = sorted({t.group for t in loaded.select()})  # groups with a valid task
    if group is not None and tuple(group) not in available:
        raise ValueError(f"group {tuple(group)} has no valid task in {taskset}; its groups: {available}")
    groups = [tuple(group)] if group is not None else available

    def run_group(tasks: list[Task]) -> dict[str, Tensor]:
        env = BimanualEnv(loaded, len(tasks) * episodes, nthread=nthread, config=config, tasks=tasks)
        try:
            zeros = zero_actions(env)
            return first_episode_metrics(env, lambda _: zeros, seed, show_progress)
        finally:
            env.close()

    def run_split(tasks: list[Task]) -> dict[str, Tensor]:
        """One env batch per group; the metrics put back in evaluate_splits's layout (env i → task i mod M)."""
        per_env = {k: torch.full((len(tasks) * episodes,), torch.nan) for k in metric_keys(config.thresholds)}
        for g in groups:
            index = [j for j, t in enumerate(tasks) if t.group == g]
            if not index:
                continue
            # the group's env k·m + i ran its task i (episode k): task index[i]'s k-th env in the whole split
            positions = torch.tensor([j + len(tasks) * k for k in range(episodes) for j in index])
            for key, values in run_group([tasks[j] for j in index]).items():
                per_env[key][positions] = values
        return per_env

    tasks_by_split = {s: [t for g in groups for t in loaded.select(g, s)] for s in SPLITS}
    scope = f"group {list(group)}" if group is not None else f"task set '{loaded.name}' ({len(groups)} groups)"
    splits, unseen = evaluate_splits(tasks_by_split, run_split, config.thresholds, episodes, scope)
    chosen = {"group": list(group)} if group is not None else {}
    return {"schema_version": SCHEMA_VERSION, "policy": "baseline", "algo": baseline, "checkpoint": None,
            "iteration": 0, "env_steps": 0, **chosen, "groups": [list(g) for g in groups],
            "action_mode": action_label(config), "taskset": str(taskset),
            "taskset_fingerprint": taskset_fingerprint(taskset), "thresholds": list(config.thresholds),
            "episodes_per_task": episodes, "deterministic": True, "splits": splits, "unseen": unseen}
