"""Object feedback on the wrists (ours, residual mode): the replayed reference is open-loop, so an object that sags
or slips in the grasp stays off its path however well the hand follows its own. This closes the loop the way a
tracking controller would: each control step the wrist slides get an offset, in residual action units, that moves
the hand along the object's position error, a proportional term plus an integral that removes a steady sag.

    error  = target − object position       (stage 2: the tracked frame x̂_t; stage 1: x̂_0, once the object is
                                             `lift` above its start height, i.e. carried, and 0 before; 0 where
                                             it exceeds `max_error`: the object has left the grasp)
    I      ← clip(I + integral · error, ±limit)      (reset with the episode)
    offset = clip(gain · error + I, ±limit)          (world frame, onto each wrist's slide axes)

The offset is added to the policy's residual action before the env clips and smooths it, so zero policy actions
are the replay with feedback (`bidexhd evaluate --baseline replay --env object_feedback.integral=…`), and a
teacher learns around it. It reads only what a state-based teacher observes (object positions, its stage), and it
runs in evaluation too: it is part of the controller, not a training aid.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from torch import Tensor

from bidexhd.errors import ArgumentError
from bidexhd.sim.leap_constants import SIDES
from bidexhd.utils.config_checks import check_number

SLIDES = 3
"""The floating wrist's first three joints: slides, whose axes span the world."""


@dataclass(kw_only=True)
class ObjectFeedbackConfig:
    gain: float = 0.0
    """Proportional gain: wrist offset (m) per metre of object position error. 0 with `integral` 0: off."""
    integral: float = 0.0
    """Integral gain: the offset's growth per control step per metre of error (0.2: a steady 1 cm sag is taken up
    at 2 mm per step)."""
    limit: float = 0.04
    """Largest wrist offset per world axis (m), for the integral and for the sum; at most the wrist slide's
    residual scale (the offset is a residual action of at most ±1)."""
    lift: float = 0.02
    """Stage 1: the feedback starts once the object is this far (m) above its start height (it is carried)."""
    max_error: float | None = None
    """No feedback on an object farther than this (m) from its target: it has left the grasp, and pulling the
    hand toward its path would take the hand away from it. None: no such gate."""

    def __post_init__(self) -> None:
        for name in ("gain", "integral", "lift"):
            check_number(self, name, minimum=0)
        check_number(self, "limit", above=0)
        if self.max_error is not None:
            check_number(self, "max_error", above=0)

    @property
    def active(self) -> bool:
        return self.gain > 0 or self.integral > 0


def slide_axes(model: mujoco.MjModel, qpos: np.ndarray, slide_qpos: dict[str, np.ndarray]) -> Tensor:
    """(2, 3, 3): per side (SIDES order), the world direction of each wrist slide at `qpos`."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    axes = []
    for side in SIDES:
        joints = [int(np.flatnonzero(model.jnt_qposadr == adr)[0]) for adr in slide_qpos[side]]
        if any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_SLIDE for j in joints):
            raise ArgumentError("EnvConfig", "object_feedback", "needs the floating wrist's slides "
                                "(scene.embodiment='floating')")
        axes.append(np.stack([data.xaxis[j] for j in joints]))
    return torch.tensor(np.stack(axes), dtype=torch.float32)


class ObjectFeedback:
    """Per-env feedback state: the integral (2N, 3), left rows then right rows, like the env's stacked rows."""

    def __init__(self, config: ObjectFeedbackConfig, num_envs: int, axes: Tensor, slide_scale: float,
                 device: torch.device):
        if config.limit > slide_scale + 1e-9:
            raise ArgumentError("EnvConfig", "object_feedback.limit", f"{config.limit} m exceeds the wrist slide's "
                                f"residual scale {slide_scale} m (residual_scale[0]): the offset is an action ≤ 1")
        self.config, self.num_envs, self.axes, self.slide_scale = config, num_envs, axes.to(device), slide_scale
        self.integral = torch.zeros(2 * num_envs, 3, device=device)
        self.actions = torch.zeros(2, num_envs, 3, device=device)
        """Per side (SIDES order): the wrist slide actions the next control step adds."""

    def reset(self, env_ids: Tensor) -> None:
        self.integral[env_ids] = 0.0
        self.integral[env_ids + self.num_envs] = 0.0
        self.actions[:, env_ids] = 0.0

    def update(self, object_pos: Tensor, initial_pos: Tensor, reference_pos: Tensor, track_target: Tensor,
               stage2: Tensor) -> None:
        """From the state after a step (rows (2N, ·); stage2 (2N,) bool): the actions of the next control step."""
        c = self.config
        carried = object_pos[:, 2] > initial_pos[:, 2] + c.lift
        target = torch.where(stage2[:, None], track_target, reference_pos)
        error = target - object_pos
        active = stage2 | carried
        if c.max_error is not None:
            active &= torch.linalg.vector_norm(error, dim=1) <= c.max_error
        error = torch.where(active[:, None], error, torch.zeros_like(error))
        self.integral = (self.integral + c.integral * error).clamp(-c.limit, c.limit)
        offset = (c.gain * error + self.integral).clamp(-c.limit, c.limit)
        n = self.num_envs
        for s in range(len(SIDES)):  # world offset onto that side's slide axes, in action units
            self.actions[s] = offset[s * n:(s + 1) * n] @ self.axes[s].T / self.slide_scale

    def add_to(self, side: str, actions: np.ndarray) -> np.ndarray:
        """A side's (N, 22) policy actions with the feedback added on its wrist slides."""
        out = actions.copy()
        out[:, :SLIDES] += self.actions[SIDES.index(side)].cpu().numpy()
        return out
