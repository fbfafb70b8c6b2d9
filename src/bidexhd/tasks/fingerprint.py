"""The identity of a task set's content: the SHA-256 of its manifest (task ids, splits, validity, build config,
assets), the digest the report compares evaluations by (`report/consistency.py`).

The file's own bytes would not do: a rebuild of the same task set writes new zip timestamps. Evaluation results
carry it ("taskset_fingerprint"), so an evaluation on one task set is never silently replaced by one on another.

A task's own digest (`task_digests`) covers what a policy learns from: its key frames, trajectories, offsets,
centres and object assets, not its split or validity. Checkpoints store the digests of the tasks they trained on, so
a teacher is never evaluated or distilled on another version of its tasks under the same ids (a task set rebuilt
after a change of the construction rules keeps the ids and moves, say, the reference timestep).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from bidexhd.errors import TaskSetError
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.cache import digest
from bidexhd.utils.npz_problems import unreadable_npz

_NOT_CONTENT = ("split", "valid", "invalid_reason")  # replay validation sets them; the task itself is unchanged


def manifest_digest(manifest: str) -> str:
    return hashlib.sha256(manifest.encode()).hexdigest()


def taskset_fingerprint(path: str | Path) -> str:
    """`manifest_digest` of the task-set file `path` (only the manifest is read)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            manifest = str(data["manifest"])
    except FileNotFoundError:
        raise TaskSetError(path, "<file>", "no such task set (build one with `bidexhd tasks build`)") from None
    except KeyError:
        raise TaskSetError(path, "manifest", "array missing (not a task-set file)") from None
    except Exception as error:
        raise TaskSetError(path, "<file>", unreadable_npz(path, error)) from None
    return manifest_digest(manifest)


def task_digests(taskset: TaskSet, tasks: list[Task]) -> dict[str, str]:
    """{task_id: digest of what a policy learns from in that task}, for `tasks` of `taskset`."""
    assets: dict[str, str] = {}

    def asset_digest(mesh_id: str) -> str:
        if mesh_id not in assets:
            a = taskset.assets[mesh_id]
            assets[mesh_id] = digest(a.mass, a.mass_rule, a.decomposition, a.visual_vertices, a.visual_faces,
                                     a.surface_points, a.grasp_samples, *a.convex_pieces)
        return assets[mesh_id]

    def task_digest(t: Task) -> str:
        scalars = {k: v for k, v in t.scalars().items() if k not in _NOT_CONTENT}
        arrays = [t.trajectory[k] for k in sorted(t.trajectory)] + [t.centres[k] for k in sorted(t.centres)]
        return digest(scalars, t.offset, *arrays, asset_digest(t.tool_mesh), asset_digest(t.object_mesh))

    return {t.task_id: task_digest(t) for t in tasks}


def require_same_tasks(run: str, trained: dict[str, str] | None, taskset: TaskSet, tasks: list[Task],
                       trained_on: str) -> None:
    """ValueError naming `run` if any of `tasks` it trained on (`trained`: its checkpoint's "task_digests") has other
    content in `taskset` than it had then; runs written before checkpoints carried digests pass."""
    ours = task_digests(taskset, [t for t in tasks if t.task_id in (trained or {})])
    changed = sorted(task_id for task_id, value in ours.items() if value != trained[task_id])
    if changed:
        listed = ", ".join(changed[:3]) + (", …" if len(changed) > 3 else "")
        raise ValueError(f"{run}: {len(changed)} of its Train tasks ({listed}) differ from the versions it trained on "
                         f"(the task set was rebuilt or changed since; it trained on {trained_on}): evaluate or distil "
                         "it on the task set it trained on, or retrain it")
