"""Run directories and evaluation JSONs read into typed records for the report.

A report input is a run directory (its `config.json`, `metrics.csv` and, once `bidexhd evaluate` has run,
`evaluation.json`) or an evaluation JSON file on its own. Malformed files raise `ReportInputError` naming
the file and the field. Evaluations written before per-episode values were stored (`episodes_values`) still load;
their tasks have no `values`, so the report shows their cells without an interval.

Action mode (`Evaluation.mode`): the evaluation JSON's "action_mode" (teachers and baselines write it); else, for a
run directory, its config.json's "env" section's "action_mode" (the env the run trained in; a student's is its
teachers') or its "teacher" section's env_overrides; else "absolute", the paper's mode, which files written before
other modes existed used.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bidexhd.tasks.taskset import SPLITS

Group = tuple[str, str, str]
POLICIES = ("teacher", "student", "bc", "baseline")
"""Baselines (`bidexhd evaluate --baseline`) are evaluation JSON files only; they list their groups like students."""
EVALUATION_FILE = "evaluation.json"
ABSOLUTE = "absolute"
"""The paper's action mode; evaluations that name none are in it."""


class ReportInputError(ValueError):
    """A run directory or evaluation file the report cannot read."""


@dataclass(frozen=True)
class TaskResult:
    task_id: str
    group: Group
    metrics: dict[str, float]
    """{"r1@0.1": share of episodes, ...}: the evaluation's per-task means."""
    episodes: int
    values: dict[str, tuple[float, ...]] = field(default_factory=dict)
    """{"r1@0.1": one value per episode, ...}; {} in files written before they were stored."""


@dataclass(frozen=True)
class Evaluation:
    """One `bidexhd evaluate` result (schema_version 1)."""

    path: Path
    policy: str
    algo: str
    """Teachers: ippo | ppo | mappo; students: dagger; BC: bc; baselines: hold | replay."""
    ablation: str
    """Teachers' reward ablation; "none" for students and BC."""
    teacher_algo: str | None
    """Students: the algorithm of the teachers they distilled (ippo | ppo)."""
    k_future: int | None
    category: str | None
    groups: tuple[Group, ...]
    thresholds: tuple[float, ...]
    iteration: int
    env_steps: int
    episodes_per_task: int
    splits: dict[str, list[TaskResult]]
    """{split: per-task results}; an empty list where the evaluated groups have no task of that split."""
    taskset: str | None = None
    """The "taskset" field: the task set file the evaluation ran on (None in files without it)."""
    action_mode: str | None = None
    """The "action_mode" field, else the run directory's config.json's (see the module doc); None: neither."""
    seed: int | None = None
    """The training seed, from the run directory's config.json (None for an evaluation file on its own)."""

    @property
    def mode(self) -> str:
        """The action mode the policy acted in ("absolute" when no file says)."""
        return self.action_mode or ABSOLUTE

    def tasks(self, split: str, group: Group) -> list[TaskResult]:
        return [t for t in self.splits[split] if t.group == group]


@dataclass
class Run:
    """One training run as the report sees it."""

    path: Path
    name: str
    policy: str
    config: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, list[float]] = field(default_factory=dict)
    """metrics.csv by column (NaN where a cell is empty); {} without a metrics.csv."""
    evaluation: Evaluation | None = None

    @property
    def wall_s(self) -> float | None:
        return self.metrics["wall_s"][-1] if self.metrics.get("wall_s") else None

    @property
    def env_steps(self) -> int | None:
        return int(self.metrics["env_steps"][-1]) if self.metrics.get("env_steps") else None


def load_runs(paths: list[str | Path]) -> list[Run]:
    if not paths:
        raise ReportInputError("no run directories or evaluation files given")
    return [load_run(p) for p in paths]


def load_run(path: str | Path) -> Run:
    path = Path(path)
    if path.is_file():
        evaluation = read_evaluation(path)
        return Run(path, path.stem, evaluation.policy, evaluation=evaluation)
    if not path.is_dir():
        raise ReportInputError(f"{path}: no such run directory or evaluation file")
    config_path = path / "config.json"
    config = _read_json(config_path) if config_path.exists() else {}
    evaluation_path = path / EVALUATION_FILE
    evaluation = read_evaluation(evaluation_path) if evaluation_path.exists() else None
    metrics = read_metrics(path / "metrics.csv") if (path / "metrics.csv").exists() else {}
    if not config and evaluation is None and not metrics:
        raise ReportInputError(f"{path}: neither config.json, metrics.csv nor {EVALUATION_FILE} (not a run directory)")
    policy = evaluation.policy if evaluation else next((p for p in POLICIES if p in config), "teacher")
    seed = config.get(policy, {}).get("seed") if isinstance(config.get(policy), dict) else None
    if evaluation is not None and isinstance(seed, int):
        evaluation = dataclasses.replace(evaluation, seed=seed)
    if evaluation is not None and evaluation.action_mode is None:
        evaluation = dataclasses.replace(evaluation, action_mode=_config_action_mode(config))
    return Run(path, path.name, policy, config, metrics, evaluation)


def _config_action_mode(config: dict[str, Any]) -> str | None:
    """config.json's "env"."action_mode", else "teacher"."env_overrides"."action_mode"; None without either."""
    env, teacher = config.get("env"), config.get("teacher")
    overrides = teacher.get("env_overrides") if isinstance(teacher, dict) else None
    for section in (env, overrides):
        if isinstance(section, dict) and isinstance(section.get("action_mode"), str):
            return section["action_mode"]
    return None


def read_metrics(path: Path) -> dict[str, list[float]]:
    """metrics.csv by column; empty cells (no finished episode yet) are NaN."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            header, rows = reader.fieldnames or [], list(reader)
    except (UnicodeDecodeError, csv.Error) as error:  # a flipped byte, NUL padding after a power cut
        raise ReportInputError(f"{path}: not a readable CSV file ({error})") from None
    missing = [key for key in ("iteration", "env_steps") if key not in header]
    if missing:
        raise ReportInputError(f"{path}: the header has no column '{missing[0]}'")
    columns: dict[str, list[float]] = {key: [] for key in header}
    for line, row in enumerate(rows, start=2):
        for key, text in row.items():
            try:
                value = float(text) if text else math.nan
                columns[key].append(value)
            except (TypeError, ValueError, KeyError):  # KeyError: a line with more cells than the header
                raise ReportInputError(f"{path}: line {line}, column '{key}': {text!r} is not a number") from None
    return columns


def read_evaluation(path: Path) -> Evaluation:
    data = _read_json(path)
    get = _Fields(data, path)
    if get("schema_version", int) != 1:
        raise ReportInputError(f"{path}: field 'schema_version': {data['schema_version']} is not 1")
    policy = data.get("policy", "teacher")  # files written before students existed are teachers'
    if policy not in POLICIES:
        raise ReportInputError(f"{path}: field 'policy': {policy!r} is not one of {', '.join(POLICIES)}")
    if policy == "teacher":
        groups = (_group(get("group", list), path, "group"),)
    else:
        groups = tuple(_group(g, path, f"groups[{i}]") for i, g in enumerate(get("groups", list)))
    split_entries = _Fields(get("splits", dict), path, "splits")
    splits = {}
    for split in SPLITS:
        rows = split_entries(split, dict).get("tasks", [])
        episodes = int(data.get("episodes_per_task", 0))
        splits[split] = [_task(row, path, f"splits.{split}.tasks[{i}]", groups, episodes)
                         for i, row in enumerate(rows)]
    return Evaluation(
        path=path, policy=policy, algo=get("algo", str), ablation=data.get("ablation", "none"),
        teacher_algo=data.get("teacher_algo"), k_future=data.get("k_future"),
        category=data.get("category", groups[0][0] if groups else None), groups=groups,
        thresholds=tuple(float(t) for t in get("thresholds", list)), iteration=int(data.get("iteration", 0)),
        env_steps=int(data.get("env_steps", 0)), episodes_per_task=int(data.get("episodes_per_task", 0)),
        splits=splits, taskset=data.get("taskset"), action_mode=data.get("action_mode"))


class _Fields:
    """data[key] with a type check; errors name the file and the dotted field."""

    def __init__(self, data: Any, path: Path, prefix: str = ""):
        self.data, self.path, self.prefix = data, path, prefix

    def __call__(self, key: str, kind: type) -> Any:
        name = f"{self.prefix}.{key}" if self.prefix else key
        if not isinstance(self.data, dict) or key not in self.data:
            raise ReportInputError(f"{self.path}: missing field '{name}'")
        value = self.data[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ReportInputError(f"{self.path}: field '{name}' should be {kind.__name__}, not {value!r}")
        return value


def _task(row: Any, path: Path, name: str, groups: tuple[Group, ...], episodes: int) -> TaskResult:
    get = _Fields(row, path, name)
    group = _group(row["group"], path, f"{name}.group") if isinstance(row, dict) and "group" in row else None
    if group is None:
        if len(groups) != 1:  # a student's rows must say which of its groups they belong to
            raise ReportInputError(f"{path}: missing field '{name}.group'")
        group = groups[0]
    metrics = {k: float(v) for k, v in row.items() if "@" in k and isinstance(v, int | float)}
    if not metrics:
        raise ReportInputError(f"{path}: field '{name}' has no r1@/r2@ metrics")
    values = _episode_values(row.get("episodes_values", {}), path, f"{name}.episodes_values")
    return TaskResult(get("task_id", str), group, metrics, int(row.get("episodes", episodes)), values)


def _episode_values(value: Any, path: Path, name: str) -> dict[str, tuple[float, ...]]:
    if not isinstance(value, dict):
        raise ReportInputError(f"{path}: field '{name}' should be {{metric: [value per episode]}}, not {value!r}")
    for key, per_episode in value.items():
        if (not isinstance(per_episode, list) or not per_episode
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in per_episode)):
            raise ReportInputError(f"{path}: field '{name}.{key}' should be a non-empty list of numbers")
    return {key: tuple(float(v) for v in per_episode) for key, per_episode in value.items()}


def _group(value: Any, path: Path, name: str) -> Group:
    if not isinstance(value, list | tuple) or len(value) != 3 or not all(isinstance(v, str) for v in value):
        raise ReportInputError(f"{path}: field '{name}' should be [verb, tool, object], not {value!r}")
    return value[0], value[1], value[2]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ReportInputError(f"{path}: not valid JSON ({error})") from None
