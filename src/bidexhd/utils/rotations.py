"""Quaternion and rotation helpers. Quaternions are always w-x-y-z, as in MuJoCo.

Vectorised over leading axes; scipy's Rotation (x-y-z-w) is used underneath.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

MIRROR_X = np.diag([-1.0, 1.0, 1.0])


def to_scipy(quat_wxyz: np.ndarray) -> Rotation:
    q = np.asarray(quat_wxyz, dtype=float)
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1).reshape(-1, 4))


def from_scipy(rotation: Rotation, shape: tuple[int, ...] = ()) -> np.ndarray:
    q = rotation.as_quat()
    wxyz = np.concatenate([q[..., 3:], q[..., :3]], axis=-1)
    return canonical(wxyz.reshape(*shape, 4))


def canonical(quat_wxyz: np.ndarray) -> np.ndarray:
    """Sign-fixed quaternion (w >= 0) so equal rotations compare equal."""
    q = np.asarray(quat_wxyz, dtype=float)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quat_wxyz, dtype=float)
    return to_scipy(q).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(matrix: np.ndarray) -> np.ndarray:
    m = np.asarray(matrix, dtype=float)
    return from_scipy(Rotation.from_matrix(m.reshape(-1, 3, 3)), m.shape[:-2])


def axis_angle_to_quat(rotvec: np.ndarray) -> np.ndarray:
    r = np.asarray(rotvec, dtype=float)
    return from_scipy(Rotation.from_rotvec(r.reshape(-1, 3)), r.shape[:-1])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def rotate(quat_wxyz: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate `vectors` (..., 3) by `quat_wxyz` (..., 4), broadcasting leading axes."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(quat_wxyz), np.asarray(vectors, dtype=float))


def quat_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle in radians between two rotations."""
    dot = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def frame_from_axes(x_axis: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    """Right-handed rotation matrices whose x is `x_axis` and whose z is closest to `z_hint`."""
    x = x_axis / np.linalg.norm(x_axis, axis=-1, keepdims=True)
    z = z_hint - np.sum(z_hint * x, axis=-1, keepdims=True) * x
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def mirror_points(points: np.ndarray) -> np.ndarray:
    """Reflect points about the x = 0 plane."""
    return np.asarray(points, dtype=float) * np.array([-1.0, 1.0, 1.0])


def mirror_object_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation of a mirrored rigid body whose mesh is mirrored too: R' = S R S."""
    m = quat_to_matrix(quat_wxyz)
    return matrix_to_quat(MIRROR_X @ m @ MIRROR_X)
