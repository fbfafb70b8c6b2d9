"""Batched quaternion helpers in torch (w-x-y-z), for observation and reward code on any device."""

from __future__ import annotations

import torch
from torch import Tensor


def quat_rotate(quat: Tensor, vec: Tensor) -> Tensor:
    """Rotate vectors (..., 3) by unit quaternions (..., 4)."""
    w, xyz = quat[..., :1], quat[..., 1:]
    t = 2.0 * torch.linalg.cross(xyz, vec, dim=-1)
    return vec + w * t + torch.linalg.cross(xyz, t, dim=-1)


def quat_conjugate(quat: Tensor) -> Tensor:
    return torch.cat((quat[..., :1], -quat[..., 1:]), dim=-1)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product of w-x-y-z quaternions (..., 4)."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - (av * bv).sum(-1, keepdim=True)
    v = aw * bv + bw * av + torch.linalg.cross(av, bv, dim=-1)
    return torch.cat((w, v), dim=-1)


def rotation_vector(quat: Tensor) -> Tensor:
    """Axis × angle (..., 3) of unit quaternions, the short way round (angle in [0, π])."""
    quat = torch.where(quat[..., :1] < 0, -quat, quat)
    sin_half = torch.linalg.vector_norm(quat[..., 1:], dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin_half, quat[..., :1])
    return quat[..., 1:] * torch.where(sin_half > 1e-9, angle / sin_half.clamp_min(1e-9), 2.0)
