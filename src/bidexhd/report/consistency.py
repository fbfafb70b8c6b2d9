"""Refuse to average evaluations that are not comparable: other task sets, ε sets or task-suite versions.

A task set is identified by its content when the evaluation's "taskset" file can be read (a digest of its
manifest: task ids, splits, validity, build config), else by the path as written. The task-suite version is the
task set's name (e.g. "grab-bimanual-v1"). Evaluations without a "taskset" field are not compared by it, but a
task that two evaluations put in different splits always means different task sets.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from bidexhd.report.cells import SPLIT_NAMES
from bidexhd.report.runs import Evaluation, ReportInputError
from bidexhd.tasks.fingerprint import manifest_digest
from bidexhd.tasks.taskset import SPLITS


@dataclass(frozen=True)
class TaskSetInfo:
    path: str
    """As the evaluation wrote it."""
    file: Path | None
    """The readable task set file; None where it cannot be read from here."""
    suite: str | None
    """The task set's name (its task-suite version); None without the file."""
    identity: str

    @property
    def label(self) -> str:
        return self.suite or Path(self.path).name


@lru_cache(maxsize=64)
def taskset_info(path: str) -> TaskSetInfo:
    file = Path(path)
    try:
        with np.load(file, allow_pickle=False) as data:
            manifest = str(data["manifest"])
        name = json.loads(manifest).get("name")
    except Exception:  # not here, not a task set: compare by the path as written
        return TaskSetInfo(path, None, None, f"path {path}")
    return TaskSetInfo(path, file, name, manifest_digest(manifest))


def shared_taskset(evals: Sequence[Evaluation]) -> TaskSetInfo | None:
    """The task set of the first evaluation that names one (after `check_comparable`, all that name one agree)."""
    return next((taskset_info(e.taskset) for e in evals if e.taskset), None)


def check_comparable(evals: Sequence[Evaluation]) -> None:
    """Raise ReportInputError naming the inputs that differ (thresholds, task-suite version, task set)."""
    named = [e for e in evals if e.taskset]
    problems = [_differ(evals, "ε sets (thresholds)", lambda e: str(list(e.thresholds)))]
    suites = [e for e in named if taskset_info(e.taskset).suite]
    problems.append(_differ(suites, "task-suite versions (task set names)", lambda e: taskset_info(e.taskset).suite))
    if not problems[-1]:
        problems.append(_differ(named, "task sets", lambda e: taskset_info(e.taskset).identity,
                                lambda e: e.taskset))
    problems.append(_split_conflict(evals))
    problems = [p for p in problems if p]
    if problems:
        raise ReportInputError("refusing to average evaluations that differ: " + "; ".join(problems))


def _differ(evals: Sequence[Evaluation], what: str, key: Callable[[Evaluation], str],
            shown: Callable[[Evaluation], str] | None = None) -> str:
    """"" when every evaluation has the same key, else "WHAT differ: A (files) vs B (files)"."""
    by_key: dict[str, list[Evaluation]] = {}
    for e in evals:
        by_key.setdefault(key(e), []).append(e)
    if len(by_key) < 2:
        return ""
    shown = shown or key
    sides = [f"{shown(es[0])} ({', '.join(e.path.as_posix() for e in es)})" for es in by_key.values()]
    return f"{what} differ: " + " vs ".join(sides)


def _split_conflict(evals: Sequence[Evaluation]) -> str:
    seen: dict[str, tuple[str, Evaluation]] = {}
    for e in evals:
        for split in SPLITS:
            for t in e.splits[split]:
                first = seen.setdefault(t.task_id, (split, e))
                if first[0] != split:
                    return (f"task sets differ in content: task '{t.task_id}' is {SPLIT_NAMES[first[0]]} in "
                            f"{first[1].path.as_posix()} but {SPLIT_NAMES[split]} in {e.path.as_posix()}")
    return ""
