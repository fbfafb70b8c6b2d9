"""Fake run directories (config.json, metrics.csv, evaluation.json) for report tests: inputs, not results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

KEYS = [f"{m}@{eps}" for eps in ("0.05", "0.075", "0.1") for m in ("r1", "r2")]


def task_row(task_id: str, group: tuple[str, str, str], value: float | list[float]) -> dict:
    """Every metric of the task is `value`, except that stricter ε gives less (value × 0.5, × 0.75) and r2 is half
    of r1. A list is one value per episode: the row then has `episodes_values` (as evaluations write them now) and
    its means are the list's mean; a number is a row as written before per-episode values were stored (2 episodes)."""
    scale = {"0.05": 0.5, "0.075": 0.75, "0.1": 1.0}
    factor = {k: scale[k.split("@")[1]] * (1.0 if k.startswith("r1") else 0.5) for k in KEYS}
    per_episode = value if isinstance(value, list) else None
    mean = sum(per_episode) / len(per_episode) if per_episode else value
    row = {"task_id": task_id, "triplet": list(group), "group": list(group),
           "episodes": len(per_episode) if per_episode else 2, **{k: mean * factor[k] for k in KEYS}}
    if per_episode:
        row["episodes_values"] = {k: [v * factor[k] for v in per_episode] for k in KEYS}
    return row


def evaluation(policy: str, splits: dict[str, list[dict]], **fields) -> dict:
    return {"schema_version": 1, "policy": policy, "checkpoint": "fake.pt", "iteration": 10, "env_steps": 1280,
            "thresholds": [0.05, 0.075, 0.1], "episodes_per_task": 2, "deterministic": True, "taskset": "fake.npz",
            "splits": {s: {"empty": not rows, "num_tasks": len(rows), "tasks": rows, "mean": None}
                       for s, rows in splits.items()},
            **fields}


def make_run(root: Path, name: str, payload: dict | None, *, config_key: str = "teacher", rows: int = 3,
             seed: int | None = None, env: dict | None = None) -> Path:
    """A run directory with `rows` metrics.csv rows and, if `payload` is given, its evaluation.json; `env`: the
    config.json's "env" section (none without it)."""
    run = root / name
    run.mkdir(parents=True)
    seeded = {"seed": seed} if seed is not None else {}
    (run / "config.json").write_text(json.dumps({config_key: {"num_envs": 4, **seeded},
                                                 **({"env": env} if env is not None else {})}))
    with (run / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, ["iteration", "env_steps", "wall_s", "episodes", *KEYS, "mean_reward"])
        writer.writeheader()
        for i in range(1, rows + 1):
            writer.writerow({"iteration": i, "env_steps": 64 * i, "wall_s": 2.0 * i, "episodes": i,
                             **{k: 0.1 * i for k in KEYS}, "mean_reward": -1.0 + 0.1 * i})
    if payload is not None:
        (run / "evaluation.json").write_text(json.dumps(payload))
    return run


def teacher(root: Path, name: str, group: tuple[str, str, str], values: dict[str, list], algo: str = "ippo",
            ablation: str = "none", seed: int | None = None, tasks: str | None = None, **fields) -> Path:
    """`values`: per split, one entry per task (see `task_row`), task ids "{tasks or name}/{split}{i}"; `seed` goes
    into config.json, `fields` into the evaluation JSON."""
    splits = {s: [task_row(f"{tasks or name}/{s}{i}", group, v) for i, v in enumerate(values.get(s, []))]
              for s in ("train", "test_comb", "test_new")}
    payload = evaluation("teacher", splits, group=list(group), algo=algo, ablation=ablation, **fields)
    payload.pop("policy")  # as written before students existed: the report must read it as a teacher
    return make_run(root, name, payload, seed=seed)


def student(root: Path, name: str, values: dict[tuple[str, str, str], dict[str, list]], *,
            policy: str = "student", teacher_algo: str = "ippo", k_future: int = 5,
            action_mode: str | None = None) -> Path:
    """`action_mode` goes into config.json's "env" section only: student evaluation JSONs do not carry it."""
    splits = {s: [task_row(f"{name}/{'_'.join(g)}/{s}{i}", g, v) for g, per in values.items()
                  for i, v in enumerate(per.get(s, []))] for s in ("train", "test_comb", "test_new")}
    groups = [list(g) for g in values]
    extra = ({"teacher_algo": teacher_algo, "k_future": k_future, "algo": "dagger"} if policy == "student"
             else {"algo": "bc"})
    return make_run(root, name, evaluation(policy, splits, category=groups[0][0], groups=groups, **extra),
                    config_key=policy, env=None if action_mode is None else {"action_mode": action_mode})
