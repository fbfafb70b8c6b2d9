"""Per-object simulation assets: convex collision pieces, mass, visual mesh and surface points."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bidexhd.assets.convex import decompose
from bidexhd.assets.masses import realistic_mass
from bidexhd.assets.registry import AssetRegistry
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.grasp_centre import surface_samples
from bidexhd.utils.rotations import rotate


@dataclass
class ObjectAsset:
    """Everything the simulator and the student need about one rigid object, in its own frame."""

    mesh_id: str
    category: str
    mass: float
    mass_rule: str
    convex_pieces: list[np.ndarray]
    decomposition: str
    visual_vertices: np.ndarray
    visual_faces: np.ndarray
    surface_points: np.ndarray
    grasp_samples: np.ndarray

    def lowest_z(self, quat: np.ndarray) -> float:
        """Lowest point's height above the object origin when the object has orientation `quat`."""
        points = np.vstack(self.convex_pieces)
        return float(rotate(quat, points)[:, 2].min())


def build_object_asset(mesh_id: str, registry: AssetRegistry, config: TaskBuildConfig) -> ObjectAsset:
    mesh = registry.load(mesh_id)
    if mesh.convex_pieces is not None:
        pieces, decomposition = mesh.convex_pieces, "shipped"
    else:
        pieces, _ = decompose(mesh.visual, config.coacd_threshold, config.coacd_max_pieces, config.seed)
        decomposition = "coacd"
    mass, rule = realistic_mass(mesh.category, pieces)
    return ObjectAsset(
        mesh_id=mesh_id,
        category=mesh.category,
        mass=mass,
        mass_rule=rule,
        convex_pieces=pieces,
        decomposition=decomposition,
        visual_vertices=np.asarray(mesh.visual.vertices, dtype=np.float32),
        visual_faces=np.asarray(mesh.visual.faces, dtype=np.int32),
        surface_points=surface_samples(mesh.visual, config.student_points, config.seed).astype(np.float32),
        grasp_samples=surface_samples(mesh.visual, config.grasp_samples, config.seed + 1),
    )
