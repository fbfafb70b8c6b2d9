"""Per-env task data as tensors: env i runs task i mod M.

Both sides are stacked along the first axis (rows 0..N-1 = left, N..2N-1 = right) so the reward and
observation code runs once for both hands. Everything the step loop needs from the task set is
gathered here once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from bidexhd.tasks.taskset import Task

SIDES = ("left", "right")
SIDE_OBJECT = {"left": "object", "right": "tool"}


@dataclass
class TaskTensors:
    task_index: Tensor  # (N,) long
    track_length: Tensor  # (N,) long
    tracking_frequency: Tensor  # (N,) long, control steps per demo step
    grasp_centre_local: Tensor  # (2N, 3) object frame
    geometric_centre_local: Tensor  # (2N, 3)
    reference_pos: Tensor  # (2N, 3) x̂_0: demo pose at the reference timestep
    reference_quat: Tensor  # (2N, 4)
    track_pos: Tensor  # (2N, Lmax, 3) tracked segment, padded with its last frame
    track_quat: Tensor  # (2N, Lmax, 4) its orientations (only reference-state starts inside stage 2 read them)
    identifier: Tensor  # (2N,) long id of the side's object in the task set


def build_task_tensors(tasks: Sequence[Task], num_envs: int, frequencies: Sequence[int],
                       identifiers: dict[str, int], device: torch.device) -> TaskTensors:
    """`frequencies[m]` is task m's f; `identifiers[mesh_id]` the one-hot index of an object."""
    env_tasks = [tasks[i % len(tasks)] for i in range(num_envs)]
    lmax = max(t.track_length for t in env_tasks)
    rows = [(t, SIDE_OBJECT[side]) for side in SIDES for t in env_tasks]

    def tensor(values, dtype=torch.float32) -> Tensor:
        return torch.as_tensor(np.asarray(values), dtype=dtype, device=device)

    def padded_track(task: Task, role: str, quantity: str = "pos") -> np.ndarray:
        track = task.tracked(f"{role}_{quantity}")
        return np.concatenate([track, np.repeat(track[-1:], lmax - len(track), 0)])

    return TaskTensors(
        task_index=tensor([i % len(tasks) for i in range(num_envs)], torch.long),
        track_length=tensor([t.track_length for t in env_tasks], torch.long),
        tracking_frequency=tensor([frequencies[i % len(tasks)] for i in range(num_envs)], torch.long),
        grasp_centre_local=tensor([t.centres[f"{r}_grasp_centre"] for t, r in rows]),
        geometric_centre_local=tensor([t.centres[f"{r}_geometric_centre"] for t, r in rows]),
        reference_pos=tensor([t.trajectory[f"{r}_pos"][t.reference] for t, r in rows]),
        reference_quat=tensor([t.trajectory[f"{r}_quat"][t.reference] for t, r in rows]),
        track_pos=tensor([padded_track(t, r) for t, r in rows]),
        track_quat=tensor([padded_track(t, r, "quat") for t, r in rows]),
        identifier=tensor([identifiers[getattr(t, f"{r}_mesh")] for t, r in rows], torch.long),
    )


def object_identifiers(all_tasks: Sequence[Task], max_objects: int) -> dict[str, int]:
    """A stable id per mesh over the whole task set (not the env's subset), so a test object keeps its id
    whatever tasks an env runs, and an object never seen in training has an id training never saw."""
    meshes = sorted({m for t in all_tasks for m in (t.tool_mesh, t.object_mesh)})
    if len(meshes) > max_objects:
        raise ValueError(f"the task set has {len(meshes)} distinct meshes, more than max_objects={max_objects}")
    return {mesh: i for i, mesh in enumerate(meshes)}
