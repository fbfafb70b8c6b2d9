"""Per-env reference hand joints for the residual action mode, stacked like the env's rows (left 0..N-1, right
N..2N-1).

Stage 1 plays row min(step + ahead, L1 − 1) of the stage-1 reference (approach, grasp, carry, then its last frame
held); stage 2 plays row min(step + ahead − reach_step, L2 − 1) of the tracked reference (`stages.reference_frame`,
which the fused CPU kernel compiles too). `ahead` = 0 gives the
current reference (observed), 1 the target of the next control step (what the residual is added to).
A task whose reference could not be built holds its initial joints (a constant reference: zero residual is the
hold-still policy there); `missing` names those tasks with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from bidexhd.sim.leap_constants import HAND_DOF, WRIST_DOF
from bidexhd.sim.reference_hands import ReferenceHands
from bidexhd.sim.servo_lead import commanded
from bidexhd.sim.stages import reference_frame

Lead = tuple[np.ndarray, float, float]
"""(servo lags (2, 22) s, control dt s, lead): how the commanded rows lead the poses (sim/servo_lead.py)."""


@dataclass
class ReferenceTensors:
    stage1: Tensor  # (2N, L1max, 22) commanded joints (sim/servo_lead.py), padded with each env's last row
    stage1_length: Tensor  # (N,) long
    track: Tensor  # (2N, L2max, 22) commanded joints
    track_length: Tensor  # (N,) long
    start_frames: np.ndarray  # (N,) rows [0, start_frames) of stage 1 a reference-state start may begin at
    stage1_pose: Tensor  # (2N, L1max, 22) the poses themselves, which reference-state starts put the hands in
    track_pose: Tensor  # (2N, L2max, 22)
    missing: dict[str, str] = field(default_factory=dict)  # task id -> why it has no reference


def build_reference_tensors(references: Sequence[ReferenceHands], initial_joints: Sequence[np.ndarray],
                            num_envs: int, device: torch.device, lead: Lead | None = None) -> ReferenceTensors:
    """`references[m]` and `initial_joints[m]` ((2, 22): the scene's start joints) of task m; env i runs task
    i mod M. `lead`: (servo lags (2, 22), control dt, lead) of the commanded rows (none: the poses)."""
    missing = {r.task_id: r.reason for r in references if not r.valid}
    per_task = []
    for reference, initial in zip(references, initial_joints, strict=True):
        if reference.valid:
            per_task.append((reference.stage1, reference.track, reference.segments["grasp"][1]))
        else:
            held = np.asarray(initial)[None]
            per_task.append((held, held, 1))
    envs = [per_task[i % len(per_task)] for i in range(num_envs)]

    def padded(arrays: list[np.ndarray]) -> Tensor:
        length = max(len(a) for a in arrays)
        rows = [np.concatenate([a, np.repeat(a[-1:], length - len(a), 0)]) for a in arrays]
        stacked = np.stack(rows)  # (N, L, 2, 22)
        return torch.as_tensor(np.concatenate([stacked[:, :, 0], stacked[:, :, 1]]), dtype=torch.float32,
                               device=device)

    def command(rows: np.ndarray) -> np.ndarray:
        return rows if lead is None else commanded(rows, *lead)

    return ReferenceTensors(
        stage1=padded([command(e[0]) for e in envs]),
        stage1_length=torch.as_tensor([len(e[0]) for e in envs], dtype=torch.long, device=device),
        track=padded([command(e[1]) for e in envs]),
        track_length=torch.as_tensor([len(e[1]) for e in envs], dtype=torch.long, device=device),
        start_frames=np.array([e[2] for e in envs]), stage1_pose=padded([e[0] for e in envs]),
        track_pose=padded([e[1] for e in envs]), missing=missing)


def reference_joints(ref: ReferenceTensors, step: Tensor, reach_step: Tensor, stage2: Tensor, ahead: int) -> Tensor:
    """(2N, 22) reference joints of every row `ahead` control steps after the current one (see the module doc)."""
    rows = torch.arange(ref.stage1.shape[0], device=step.device)
    both = lambda x: torch.cat((x, x))  # noqa: E731
    frame = both(reference_frame(step, reach_step, stage2, ahead, ref.stage1_length, ref.track_length))
    # each gather is clipped to its own array: only the row of the env's current stage is kept
    first = ref.stage1[rows, frame.clamp_max(ref.stage1.shape[1] - 1)]
    second = ref.track[rows, frame.clamp_max(ref.track.shape[1] - 1)]
    return torch.where(both(stage2)[:, None], second, first)


def feedforward_displacement(ref: ReferenceTensors, step: Tensor, reach_step: Tensor, stage2: Tensor,
                             origin: Tensor) -> Tensor:
    """(2N, 22) `track_feedforward`'s addition to the next control step's joint targets: in stage 2 the wrist (or
    arm) joints' reference displacement from tracked row `origin` (N,) to the next control step's row; zero in stage 1
    and on the fingers."""
    rows = torch.arange(ref.track.shape[0], device=step.device)
    both = lambda x: torch.cat((x, x))  # noqa: E731
    start = torch.minimum(origin, ref.track_length - 1)
    moved = reference_joints(ref, step, reach_step, stage2, ahead=1) - ref.track[rows, both(start)]
    wrist = torch.zeros(moved.shape[1], dtype=torch.bool, device=step.device)
    wrist[:WRIST_DOF] = True
    return torch.where(both(stage2)[:, None] & wrist, moved, torch.zeros_like(moved))


def needed_steps(stage1_steps: Tensor | int, frequency: Tensor, track_length: Tensor, u: int) -> Tensor:
    """(N,) control steps an env's episode needs: stage 1 (the reference's, in residual mode), the u-step hold,
    the tracked segment at the tracking clock."""
    return stage1_steps + u + (track_length - 1) * frequency


def residual_scales(scale: Sequence[float], embodiment: str) -> np.ndarray:
    """(44,) offset per unit action of both sides' joints from (wrist slide, wrist hinge or arm joint, finger)."""
    slide, hinge, finger = (float(x) for x in scale)
    wrist = [slide] * 3 + [hinge] * 3 if embodiment == "floating" else [hinge] * WRIST_DOF
    return np.array((wrist + [finger] * HAND_DOF) * 2, dtype=np.float32)
