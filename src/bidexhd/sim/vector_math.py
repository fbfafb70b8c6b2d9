"""The vector maths of the env step, written once over components for the torch step and the fused CPU kernel.

The state read (joints scaled to [-1, 1], the grasp centre posed on the object), the reward's distances and
rotation angle, the metrics' and terminations' distances: each is a plain function of components and the primitives
of sim/elementwise.py. Torch calls it on component tensors (the adapters at the end of this file take (..., 3) and
(..., 4) batches); `fused_step._scalar_version` compiles the same code for one row's numbers.

The arithmetic is spelled out, not `torch.linalg.vector_norm` or a cross product, so that both paths round alike.
"""

from __future__ import annotations

import torch
from torch import Tensor

from bidexhd.sim.elementwise import absolute, atan2, sqrt


def distance(ax, ay, az, bx, by, bz):
    """‖a − b‖ of two 3-vectors."""
    return sqrt((ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2)


def rotation_angle(aw, ax, ay, az, bw, bx, by, bz):
    """Geodesic angle (rad, in [0, π]) between two rotations given as w-x-y-z quaternions.

    atan2 of the relative quaternion is accurate near zero (acos of a dot product is not) and needs no
    normalisation; |w| makes q and −q the same rotation.
    """
    w = aw * bw + ax * bx + ay * by + az * bz
    c0, c1, c2 = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    v0, v1, v2 = aw * bx - bw * ax - c0, aw * by - bw * ay - c1, aw * bz - bw * az - c2
    return 2.0 * atan2(sqrt(v0 * v0 + v1 * v1 + v2 * v2), absolute(w))


def posed_point(px, py, pz, w, x, y, z, vx, vy, vz):
    """p + q·v·q*: a point v of a body's frame placed at the body's position p and w-x-y-z rotation q.

    q·v·q* is v + w t + xyz × t with t = 2 xyz × v.
    """
    t0, t1, t2 = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (px + vx + w * t0 + (y * t2 - z * t1), py + vy + w * t1 + (z * t0 - x * t2),
            pz + vz + w * t2 + (x * t1 - y * t0))


def scaled_joint(value, low, span):
    """A joint value scaled from its range [low, low + span] to [-1, 1]."""
    return 2.0 * (value - low) / span - 1.0


# ---- torch adapters: (..., 3) points and (..., 4) quaternions -------------------------------------------------


def distances(a: Tensor, b: Tensor) -> Tensor:
    """‖a − b‖ over the last axis of two broadcastable (..., 3) batches."""
    return distance(*a.unbind(-1), *b.unbind(-1))


def rotation_angles(qa: Tensor, qb: Tensor) -> Tensor:
    """`rotation_angle` of two broadcastable (..., 4) batches of w-x-y-z quaternions."""
    return rotation_angle(*qa.unbind(-1), *qb.unbind(-1))


def posed_points(position: Tensor, quat: Tensor, local: Tensor) -> Tensor:
    """`posed_point` of (..., 3) positions, (..., 4) quaternions and (..., 3) local points, as (..., 3)."""
    return torch.stack(posed_point(*position.unbind(-1), *quat.unbind(-1), *local.unbind(-1)), dim=-1)
