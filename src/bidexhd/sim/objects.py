"""Tool and target object as free bodies built from an `ObjectAsset` (body frame = the asset's frame)."""

from __future__ import annotations

import hashlib

import mujoco
import numpy as np
import trimesh

from bidexhd.sim.leap_hand import ALL_BITS, COLLIDER_GROUP, CONTACT_SOLIMP, CONTACT_SOLREF, OBJECT_BIT
from bidexhd.tasks.object_assets import ObjectAsset

OBJECT_VISUAL_GROUP = 2
OBJECT_RGBA = {"tool": (0.85, 0.45, 0.15, 1.0), "object": (0.2, 0.55, 0.85, 1.0)}


_INERTIA_CACHE: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}


def hull_inertia(pieces: list[np.ndarray], mass: float) -> tuple[np.ndarray, np.ndarray]:
    """COM and full inertia (ixx, iyy, izz, ixy, ixz, iyz) of the union of the convex pieces' hulls,
    uniform density scaled to `mass`. Overlaps are counted twice; CoACD pieces barely overlap.
    Cached by content: it is half the cost of building a scene and assets repeat across tasks."""
    key = (hashlib.sha1(b"".join(np.ascontiguousarray(p, dtype=np.float64).tobytes() for p in pieces)).hexdigest(),
           float(mass))
    if key not in _INERTIA_CACHE:
        _INERTIA_CACHE[key] = _hull_inertia(pieces, mass)
    return _INERTIA_CACHE[key]


def _hull_inertia(pieces: list[np.ndarray], mass: float) -> tuple[np.ndarray, np.ndarray]:
    hulls = [trimesh.convex.convex_hull(np.asarray(p, dtype=float)) for p in pieces]
    volumes = np.array([h.volume for h in hulls])
    if volumes.sum() <= 0:
        raise ValueError("object has no volume: every convex piece is degenerate")
    com = (volumes[:, None] * np.array([h.center_mass for h in hulls])).sum(0) / volumes.sum()
    inertia = np.zeros((3, 3))
    for hull, volume in zip(hulls, volumes, strict=True):
        d = hull.center_mass - com
        # trimesh's moment_inertia is about the hull's own COM, for density 1.
        inertia += hull.moment_inertia + volume * (d @ d * np.eye(3) - np.outer(d, d))
    inertia *= mass / volumes.sum()
    return com, inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]


def add_free_object(spec: mujoco.MjSpec, name: str, asset: ObjectAsset, pos: np.ndarray,
                    friction: tuple[float, float, float], condim: int) -> mujoco.MjsBody:
    """A free body named `name` with joint `{name}_joint`: convex pieces collide, the visual mesh renders."""
    com, inertia = hull_inertia(asset.convex_pieces, asset.mass)
    body = spec.worldbody.add_body(name=name, pos=pos, mass=asset.mass, ipos=com, fullinertia=inertia,
                                   explicitinertial=True)
    body.add_freejoint(name=f"{name}_joint")
    for k, piece in enumerate(asset.convex_pieces):
        mesh = spec.add_mesh(name=f"{name}_piece{k}", uservert=np.asarray(piece, dtype=np.float32).ravel())
        body.add_geom(name=f"{name}_piece{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                      contype=OBJECT_BIT, conaffinity=ALL_BITS, group=COLLIDER_GROUP, density=0,
                      friction=friction, condim=condim, solref=CONTACT_SOLREF, solimp=CONTACT_SOLIMP,
                      rgba=[*OBJECT_RGBA[name][:3], 0.5])
    visual = spec.add_mesh(name=f"{name}_visual", uservert=asset.visual_vertices.astype(np.float32).ravel(),
                           userface=asset.visual_faces.astype(np.int32).ravel(),
                           inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    body.add_geom(name=f"{name}_visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=visual.name, contype=0,
                  conaffinity=0, group=OBJECT_VISUAL_GROUP, density=0, rgba=OBJECT_RGBA[name])
    return body


def resting_height(asset: ObjectAsset, table_height: float) -> float:
    """Body z that puts the lowest vertex (identity orientation) on the table top."""
    return table_height - asset.lowest_z(np.array([1.0, 0.0, 0.0, 0.0]))
