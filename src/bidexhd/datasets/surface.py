"""Approximate point-to-surface distances for moving rigid meshes, via dense seeded surface samples."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from bidexhd.utils.rotations import quat_to_matrix


class SurfaceSampler:
    """Distances from world points to a mesh at given poses; accurate to the sample spacing (~3 mm)."""

    def __init__(self, mesh: trimesh.Trimesh, num_samples: int = 8192, seed: int = 0):
        points, _ = trimesh.sample.sample_surface(mesh, num_samples, seed=seed)
        self.points = np.asarray(points, dtype=float)
        self.tree = cKDTree(self.points)

    def distances(self, points: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """points (N, K, 3) world, pose (N, 3)/(N, 4) per frame -> (N, K) distances."""
        rot = quat_to_matrix(quat)
        local = np.einsum("nji,nkj->nki", rot, points - pos[:, None, :])
        dist, _ = self.tree.query(local.reshape(-1, 3))
        return dist.reshape(points.shape[:2])

    def world_points(self, pos: np.ndarray, quat: np.ndarray, stride: int = 8) -> np.ndarray:
        """(N, S, 3) subsampled surface points at each frame's pose."""
        rot = quat_to_matrix(quat)
        return np.einsum("nij,sj->nsi", rot, self.points[::stride]) + pos[:, None, :]
