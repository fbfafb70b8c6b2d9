"""Pieces of the scene that do not depend on the embodiment: table, lights, camera, sensors, indices."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.leap_hand import ALL_BITS, CONTACT_SOLIMP, CONTACT_SOLREF, STATIC_BIT
from bidexhd.sim.scene_config import SceneConfig
from bidexhd.utils.rotations import matrix_to_quat

TABLE_HALF_XY = (0.75, 0.575)
TABLE_CENTRE_Y = 0.675
"""The table spans y 0.1…1.25: in front of the bases, past a straight arm's hand (y ≈ 1.1)."""
CAMERA = "workspace"
CAMERA_POS, CAMERA_TARGET = (0.0, -0.35, 1.9), (0.0, 0.55, 0.75)
"""Behind and above the bases, between them, looking down at the workspace."""
OFFSCREEN_SIZE = (1280, 960)


def look_at(pos, target) -> np.ndarray:
    """Camera quaternion looking from `pos` at `target` with world z up (cameras look along their −z)."""
    forward = np.subtract(target, pos) / np.linalg.norm(np.subtract(target, pos))
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return matrix_to_quat(np.stack([right, np.cross(right, forward), -forward], axis=-1))


def add_stage(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    world = spec.worldbody
    static = {"contype": STATIC_BIT, "conaffinity": ALL_BITS & ~STATIC_BIT, "friction": config.table_friction,
              "solref": CONTACT_SOLREF, "solimp": CONTACT_SOLIMP}
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], rgba=[0.55, 0.58, 0.6, 1],
                   **static)
    half_z = config.table_height / 2
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, TABLE_CENTRE_Y, half_z],
                   size=[*TABLE_HALF_XY, half_z], rgba=[0.72, 0.6, 0.45, 1], **static)
    world.add_light(name="top", pos=[0, 0.5, 3.0], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=[0.6, 0.6, 0.6], castshadow=False)
    world.add_light(name="front", pos=[0, -1.0, 2.0], dir=[0, 0.6, -0.8], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=[0.3, 0.3, 0.3], castshadow=False)
    world.add_camera(name=CAMERA, pos=CAMERA_POS, quat=look_at(CAMERA_POS, CAMERA_TARGET), fovy=60)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = OFFSCREEN_SIZE


def _sensor(spec: mujoco.MjSpec, name: str, kind: str, objtype: mujoco.mjtObj, objname: str) -> None:
    spec.add_sensor(name=name, type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"), objtype=objtype,
                    objname=objname)


def add_sensors(spec: mujoco.MjSpec) -> None:
    """Per side: palm pose, fingertip positions and its object's pose and velocities, all in the world frame.

    Objects use the body frame (`xbody`: the asset's frame, as the task trajectories), not the COM."""
    site, body = mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_XBODY
    for side in leap.SIDES:
        prefix, obj = leap.PREFIX[side], leap.HANDED_OBJECT[side]
        _sensor(spec, f"{side}_palm_pos", "framepos", site, f"{prefix}palm")
        _sensor(spec, f"{side}_palm_quat", "framequat", site, f"{prefix}palm")
        for k in range(len(leap.TIP_BODIES)):
            _sensor(spec, f"{side}_tip{k}_pos", "framepos", site, f"{prefix}tip{k}")
        for quantity in ("pos", "quat", "linvel", "angvel"):
            _sensor(spec, f"{side}_obj_{quantity}", f"frame{quantity}", body, obj)


def robot_joint_names(model: mujoco.MjModel, side: str) -> list[str]:
    """The side's 22 joints in actuator order (6 wrist or arm, then 16 hand)."""
    prefix = leap.PREFIX[side]
    return [model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)
            if model.actuator(a).name.startswith(prefix)]


@dataclass
class SideIndex:
    """Addresses of one side's robot and its object in the compiled model (identical across tasks)."""

    name: str
    prefix: str
    object_name: str
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    ctrl_range: np.ndarray
    tip_site_ids: np.ndarray
    palm_site_id: int
    object_body_id: int
    object_qpos_adr: int
    object_dof_adr: int


def side_index(model: mujoco.MjModel, side: str) -> SideIndex:
    prefix, obj = leap.PREFIX[side], leap.HANDED_OBJECT[side]
    actuators = np.array([a for a in range(model.nu) if model.actuator(a).name.startswith(prefix)])
    joints = model.actuator_trnid[actuators, 0]
    free = model.joint(f"{obj}_joint").id
    return SideIndex(
        name=side, prefix=prefix, object_name=obj,
        qpos_adr=model.jnt_qposadr[joints].copy(), dof_adr=model.jnt_dofadr[joints].copy(),
        actuator_ids=actuators, ctrl_range=model.actuator_ctrlrange[actuators].copy(),
        tip_site_ids=np.array([model.site(f"{prefix}tip{k}").id for k in range(len(leap.TIP_BODIES))]),
        palm_site_id=int(model.site(f"{prefix}palm").id), object_body_id=int(model.body(obj).id),
        object_qpos_adr=int(model.jnt_qposadr[free]), object_dof_adr=int(model.jnt_dofadr[free]),
    )
