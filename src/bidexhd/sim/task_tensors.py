"""Per-env task data as (num_envs, ...) tensors: env i runs task i mod M.

Everything the reward, the stage machine and the observations need from the task set is gathered once
here, so the step loop only indexes tensors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from bidexhd.tasks.taskset import Task

SIDE_OBJECT = {"left": "object", "right": "tool"}


@dataclass
class SideTaskTensors:
    grasp_centre_local: Tensor  # (N, 3) object frame
    geometric_centre_local: Tensor  # (N, 3)
    reference_pos: Tensor  # (N, 3) x̂_0: demo pose at the reference timestep
    reference_quat: Tensor  # (N, 4)
    track_pos: Tensor  # (N, Lmax, 3) tracked segment, padded with its last frame
    identifier: Tensor  # (N,) long id of this side's object in the task set


@dataclass
class TaskTensors:
    task_index: Tensor  # (N,) long
    track_length: Tensor  # (N,) long
    tracking_frequency: Tensor  # (N,) long, control steps per demo step
    left: SideTaskTensors
    right: SideTaskTensors

    def side(self, name: str) -> SideTaskTensors:
        return self.left if name == "left" else self.right


def build_task_tensors(tasks: Sequence[Task], num_envs: int, frequencies: Sequence[int],
                       identifiers: dict[str, int], device: torch.device) -> TaskTensors:
    """`frequencies[m]` is task m's f; `identifiers[mesh_id]` the one-hot index of an object."""
    env_tasks = [tasks[i % len(tasks)] for i in range(num_envs)]
    lmax = max(t.track_length for t in tasks)

    def tensor(values, dtype=torch.float32) -> Tensor:
        return torch.as_tensor(np.asarray(values), dtype=dtype, device=device)

    def side(name: str) -> SideTaskTensors:
        role = SIDE_OBJECT[name]
        padded = []
        for t in env_tasks:
            track = t.tracked(f"{role}_pos")
            padded.append(np.concatenate([track, np.repeat(track[-1:], lmax - len(track), 0)]))
        return SideTaskTensors(
            grasp_centre_local=tensor([t.centres[f"{role}_grasp_centre"] for t in env_tasks]),
            geometric_centre_local=tensor([t.centres[f"{role}_geometric_centre"] for t in env_tasks]),
            reference_pos=tensor([t.trajectory[f"{role}_pos"][t.reference] for t in env_tasks]),
            reference_quat=tensor([t.trajectory[f"{role}_quat"][t.reference] for t in env_tasks]),
            track_pos=tensor(padded),
            identifier=tensor([identifiers[getattr(t, f"{role}_mesh")] for t in env_tasks], torch.long),
        )

    return TaskTensors(
        task_index=tensor([i % len(tasks) for i in range(num_envs)], torch.long),
        track_length=tensor([t.track_length for t in env_tasks], torch.long),
        tracking_frequency=tensor([frequencies[i % len(tasks)] for i in range(num_envs)], torch.long),
        left=side("left"),
        right=side("right"),
    )


def object_identifiers(all_tasks: Sequence[Task], max_objects: int) -> dict[str, int]:
    """A stable id per mesh over the whole task set (not the env's subset), so a test object keeps its id
    whatever tasks an env runs, and an object never seen in training has an id training never saw."""
    meshes = sorted({m for t in all_tasks for m in (t.tool_mesh, t.object_mesh)})
    if len(meshes) > max_objects:
        raise ValueError(f"the task set has {len(meshes)} distinct meshes, more than max_objects={max_objects}")
    return {mesh: i for i, mesh in enumerate(meshes)}
