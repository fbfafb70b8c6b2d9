"""The scene of every task of a batch in one model, for MuJoCo Warp: per-world meshes, masses and inertias.

MuJoCo Warp steps all its worlds on one model, but the model fields whose array spec starts with `*` may
hold one row per world (row = world mod rows); `geom_dataid` is one of them, and a mesh geom whose row says
-1 is absent from that world (no broadphase pair, no contact). So the tool and the object each get as many
collision-geom slots as the most convex pieces of any of their candidate assets, and every candidate piece is
a mesh of the model. Row r (task r of the batch) is compiled as its own MjModel of identical sizes: its slots
point at its assets' pieces, its bodies carry its masses, inertias and start poses. `physics_warp` copies
every per-world field that differs between the rows into the one device model and marks unused slots -1.

Robots, sensors, joints and actuators come first and in the same order as in `scene.build_scene`, so the
index layout (`Scene.left`, `.right`, `.sensor_slices`) equals the CPU scenes'. Visual meshes are left out:
they never collide, and rendering uses the CPU scenes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from bidexhd.sim.leap_hand import ALL_BITS, COLLIDER_GROUP, CONTACT_SOLIMP, CONTACT_SOLREF, OBJECT_BIT
from bidexhd.sim.objects import OBJECT_RGBA, hull_inertia
from bidexhd.sim.scene import Scene, SceneConfig, object_start, robot_spec, scene_from_model
from bidexhd.sim.scene_parts import add_sensors
from bidexhd.tasks.object_assets import ObjectAsset
from bidexhd.tasks.taskset import Task, TaskSet

ROLES = ("object", "tool")


@dataclass
class BatchedScene:
    scene: Scene
    """Row 0's scene: its model is the one put on the device, its index layout is every row's."""
    row_models: list[mujoco.MjModel]
    """One model per task of the batch (world w runs row w mod len(row_models)), all of identical sizes."""
    absent_geoms: np.ndarray
    """(rows, ngeom) bool: slot geoms that have no piece in that row (their per-world dataid becomes -1)."""

    @property
    def initial_qpos(self) -> np.ndarray:
        """(rows, nq): each row's start configuration (objects resting at their own heights)."""
        return np.stack([model.qpos0 for model in self.row_models])


def _candidates(taskset: TaskSet, tasks: Sequence[Task], role: str) -> list[str]:
    meshes = [task.tool_mesh if role == "tool" else task.object_mesh for task in tasks]
    return list(dict.fromkeys(meshes))


def _mesh_name(role: str, asset_index: int, piece: int) -> str:
    return f"{role}{asset_index}_piece{piece}"


def _add_slot_body(spec: mujoco.MjSpec, role: str, asset: ObjectAsset, asset_index: int, slots: int,
                   config: SceneConfig) -> None:
    """The free body `role` with `slots` collision geoms; slots past the asset's pieces repeat piece 0
    (compiled, then made absent per world)."""
    com, inertia = hull_inertia(asset.convex_pieces, asset.mass)
    body = spec.worldbody.add_body(name=role, pos=object_start(config, role, asset), mass=asset.mass, ipos=com,
                                   fullinertia=inertia, explicitinertial=True)
    body.add_freejoint(name=f"{role}_joint")
    for slot in range(slots):
        piece = slot if slot < len(asset.convex_pieces) else 0
        body.add_geom(name=f"{role}_slot{slot}", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=_mesh_name(role, asset_index, piece), contype=OBJECT_BIT, conaffinity=ALL_BITS,
                      group=COLLIDER_GROUP, density=0, friction=config.object_friction, condim=config.object_condim,
                      solref=CONTACT_SOLREF, solimp=CONTACT_SOLIMP, rgba=OBJECT_RGBA[role])


def build_batched_scene(taskset: TaskSet, config: SceneConfig | None = None,
                        tasks: Sequence[Task] | None = None) -> BatchedScene:
    """One row per task (default: every task of the set), in order."""
    config = config or SceneConfig()
    tasks = list(taskset.tasks if tasks is None else tasks)
    if not tasks:
        raise ValueError("build_batched_scene: no tasks")
    candidates = {role: _candidates(taskset, tasks, role) for role in ROLES}
    slots = {role: max(len(taskset.assets[m].convex_pieces) for m in meshes) for role, meshes in candidates.items()}
    models, absent, cache = [], [], {}
    for task in tasks:
        key = (task.object_mesh, task.tool_mesh)
        if key not in cache:
            spec = robot_spec(config)
            for role, meshes in candidates.items():
                for index, mesh_id in enumerate(meshes):
                    for piece, vertices in enumerate(taskset.assets[mesh_id].convex_pieces):
                        spec.add_mesh(name=_mesh_name(role, index, piece),
                                      uservert=np.asarray(vertices, dtype=np.float32).ravel())
            for role, mesh_id in zip(ROLES, key, strict=True):
                _add_slot_body(spec, role, taskset.assets[mesh_id], candidates[role].index(mesh_id), slots[role],
                               config)
            add_sensors(spec)
            model = spec.compile()
            missing = np.zeros(model.ngeom, dtype=bool)
            for role, mesh_id in zip(ROLES, key, strict=True):
                for slot in range(len(taskset.assets[mesh_id].convex_pieces), slots[role]):
                    missing[model.geom(f"{role}_slot{slot}").id] = True
            cache[key] = (model, missing)
        models.append(cache[key][0])
        absent.append(cache[key][1])
    _check_sizes(models)
    first = tasks[0]
    scene = scene_from_model(models[0], config, first.tool_mesh, first.object_mesh)
    return BatchedScene(scene=scene, row_models=models, absent_geoms=np.stack(absent))


def _check_sizes(models: list[mujoco.MjModel]) -> None:
    def sizes(m: mujoco.MjModel) -> tuple[int, ...]:
        return (m.nq, m.nv, m.nu, m.na, m.nbody, m.ngeom, m.nmesh, m.nmeshvert, m.nsensordata)

    for row, model in enumerate(models):
        if sizes(model) != sizes(models[0]):
            raise ValueError(f"batched scene row {row}: model sizes {sizes(model)} differ from row 0's "
                             f"{sizes(models[0])}")
