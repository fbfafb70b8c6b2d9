"""Functional grasp centres (paper Eq. 2) and the geometric-centre variant used by the w/o-gc ablation.

The human wrist and four fingertips at the reference timestep are averaged into an anchor; the grasp
centre is the mean of the L surface samples nearest to it. It is stored in the object frame so it
moves with the object in simulation.
"""

from __future__ import annotations

import numpy as np
import trimesh

from bidexhd.utils.rotations import quat_to_matrix


def surface_samples(mesh: trimesh.Trimesh, count: int, seed: int) -> np.ndarray:
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points, dtype=np.float64)


def to_object_frame(points: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    return (np.asarray(points) - pos) @ quat_to_matrix(quat)


def grasp_centre(samples: np.ndarray, wrist: np.ndarray, fingertips: np.ndarray, object_pos: np.ndarray,
                 object_quat: np.ndarray, neighbours: int) -> np.ndarray:
    """samples (S, 3) in the object frame; hand keypoints and object pose in the world at the reference."""
    anchor_world = np.vstack([wrist[None], fingertips]).mean(axis=0)
    anchor = to_object_frame(anchor_world, object_pos, object_quat)
    nearest = np.argsort(np.linalg.norm(samples - anchor, axis=1))[:neighbours]
    return samples[nearest].mean(axis=0)


def geometric_centre(samples: np.ndarray) -> np.ndarray:
    """Area-weighted surface centroid (surface samples are uniform in area)."""
    return samples.mean(axis=0)
