"""The compiled MjModel's visible geoms as triangle meshes in their body frames, and body poses from qpos.

What MuJoCo's renderer draws by default (geom groups 0-2) and what a browser can show: mesh geoms with their own
vertices, boxes as 12 triangles. Planes (the floor) are left out, and so are the hands' collision primitives
(group 3), which MuJoCo hides too.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from bidexhd.utils.rotations import quat_to_matrix

VISIBLE_GROUPS = 3
"""Geom groups below this are drawn (MuJoCo's default visibility)."""


@dataclass(frozen=True)
class GeomMesh:
    name: str
    """The geom's name, or geom<id> when it has none."""
    body: int
    """Id of the body it moves with."""
    vertices: np.ndarray
    """(V, 3) float32 in the body frame."""
    faces: np.ndarray
    """(F, 3) int32."""
    rgb: tuple[int, int, int]
    """0-255 colour (the geom's rgba, or its material's)."""


def geom_meshes(model: mujoco.MjModel) -> list[GeomMesh]:
    meshes = []
    for g in range(model.ngeom):
        if model.geom_group[g] >= VISIBLE_GROUPS or model.geom_rgba[g][3] == 0:
            continue
        local = _local_mesh(model, g)
        if local is None:
            continue
        vertices, faces = local
        rotation = quat_to_matrix(model.geom_quat[g])
        in_body = vertices @ rotation.T + model.geom_pos[g]
        name = model.geom(g).name or f"geom{g}"
        meshes.append(GeomMesh(name, int(model.geom_bodyid[g]), in_body.astype(np.float32), faces.astype(np.int32),
                               _colour(model, g)))
    return meshes


def _local_mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = model.geom_dataid[g]
        start, count = model.mesh_vertadr[m], model.mesh_vertnum[m]
        face_start, face_count = model.mesh_faceadr[m], model.mesh_facenum[m]
        # compiled mesh vertices are already in the mesh frame the geom pose refers to
        return (model.mesh_vert[start:start + count].astype(float),
                model.mesh_face[face_start:face_start + face_count])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        box = trimesh.creation.box(extents=2 * model.geom_size[g])
        return np.asarray(box.vertices), np.asarray(box.faces)
    return None


def _colour(model: mujoco.MjModel, g: int) -> tuple[int, int, int]:
    material = model.geom_matid[g]
    rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[g]
    return tuple(round(255 * float(c)) for c in rgba[:3])


def body_poses(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions (nbody, 3), quaternions wxyz (nbody, 4)) of every body at `qpos` (kinematics only)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data.xpos.copy(), data.xquat.copy()
