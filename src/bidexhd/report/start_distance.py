"""Per task, how far each object starts from its reference position x̂_0 (stage 1's target), in metres.

From the task set's replay-validation report when there is one next to it (`<stem>.<embodiment>.validation.json`
from `bidexhd tasks validate`, field `start_reference_distance`; the first embodiment in name order), else
computed from the task set: the object's start in the default scene (`bidexhd.sim.scene.object_start` with
`SceneConfig()`) to `task.trajectory[f"{key}_pos"][task.reference]`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bidexhd.report.consistency import TaskSetInfo

Distances = dict[str, dict[str, float]]
"""{task id: {"left": m, "right": m}}."""


def start_distances(info: TaskSetInfo | None) -> tuple[Distances, str]:
    """(distances, where they come from, for the caption); ({}, why not) when the task set is not readable."""
    if info is None or info.file is None:
        where = f"task set {info.path} not found" if info else "the evaluations name no task set"
        return {}, f"start→reference distances unknown ({where})"
    stem = info.file.name.removesuffix(".npz")
    for report in sorted(info.file.parent.glob(f"{stem}.*.validation.json")):
        distances = _from_validation(report)
        if distances:
            return distances, f"start→reference distances from {report.as_posix()}"
    try:
        distances = _from_taskset(info.file)
    except (ValueError, KeyError, OSError) as error:  # TaskSetError is a ValueError
        return {}, f"start→reference distances unknown ({error})"
    return distances, f"start→reference distances computed from {info.file.as_posix()} (default scene)"


def _from_validation(path: Path) -> Distances:
    try:
        reports = json.loads(path.read_text()).get("reports", [])
    except (OSError, json.JSONDecodeError):
        return {}
    return {r["task_id"]: r["start_reference_distance"] for r in reports
            if isinstance(r, dict) and r.get("start_reference_distance")}


def _from_taskset(path: Path) -> Distances:
    from bidexhd.sim.leap_constants import HANDED_OBJECT
    from bidexhd.sim.scene import SceneConfig, object_start
    from bidexhd.tasks.taskset import TaskSet

    taskset, config = TaskSet.load(path), SceneConfig()
    distances = {}
    for task in taskset.tasks:
        meshes = {"tool": task.tool_mesh, "object": task.object_mesh}
        distances[task.task_id] = {
            side: float(np.linalg.norm(object_start(config, key, taskset.assets[meshes[key]])
                                       - task.trajectory[f"{key}_pos"][task.reference]))
            for side, key in HANDED_OBJECT.items()}
    return distances
