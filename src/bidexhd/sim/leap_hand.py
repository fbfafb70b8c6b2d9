"""The LEAP hand as a child spec ready to attach: drives, colliders, contact bits, sites, palm frame."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from bidexhd.demonstrations.hand_frame import hand_frame_from_keypoints
from bidexhd.sim import leap_constants as leap
from bidexhd.utils.rotations import matrix_to_quat, quat_to_matrix

# Contact bits. A pair collides when (contype1 & conaffinity2) or (contype2 & conaffinity1).
# Every geom sets one contype bit and accepts every bit but its own group's, except objects, which
# accept their own too, so: hand–own hand/arm never (no self-contacts), hand–other hand, hand–object,
# hand–table, object–object and object–table always; table–floor never (both static anyway).
STATIC_BIT, OBJECT_BIT = 1, 2
SIDE_BIT = {"left": 4, "right": 8}
ALL_BITS = STATIC_BIT | OBJECT_BIT | SIDE_BIT["left"] | SIDE_BIT["right"]
COLLIDER_GROUP, VISUAL_GROUP = 3, 1
"""Geom groups: collision primitives are hidden by default in renders (groups 0-2 shown)."""
# Contact softness of every collision geom. timeconst 0.01 is the stiffest that is safe at dt 0.005
# (MuJoCo needs ≥ 2 dt). Measured with fingers pressing random targets onto the objects, 2 s at dt 0.005:
# Menagerie's near-rigid values (0.0001; solimp 0.999) fling objects at 9-12 m/s and sink 36-45 mm;
# MuJoCo's defaults (0.02; 0.9-0.95) let fingertips sink up to 8.6 mm; these: up to 3-6 mm, p95 1.5-3.4
# mm, resting objects ≤ 0.05 mm.
CONTACT_SOLREF = (0.01, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)


def side_bits(side: str) -> tuple[int, int]:
    """(contype, conaffinity) of every collision geom of a side's robot (hand and arm)."""
    return SIDE_BIT[side], ALL_BITS & ~SIDE_BIT[side]


@dataclass(frozen=True)
class PalmFrame:
    """The palm site pose and the keypoints it was computed from, in the hand-root frame at q = 0."""

    pos: np.ndarray
    quat: np.ndarray
    wrist: np.ndarray
    knuckles: np.ndarray


@cache
def palm_frame(side: str) -> PalmFrame:
    """Calibrate the palm frame from the Menagerie model itself.

    Keypoints: the index, middle and ring MCP body origins, and a wrist point at the proximal end of the
    palm (the lowest x of the palm collision boxes, fingers pointing +x) level with the middle knuckle.
    The frame follows `hand_frame_from_keypoints` (ring in place of little); its origin, the palm
    centre, is halfway between wrist point and middle knuckle, where the task builder puts palm targets.
    """
    model = mujoco.MjModel.from_xml_path(str(leap.hand_xml(side)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    knuckles = np.array([data.xpos[model.body(name).id] for name in leap.KNUCKLE_BODIES])
    palm_id = model.body("palm").id
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    boxes = [g for g in range(model.ngeom) if model.geom_bodyid[g] == palm_id and model.geom_contype[g]]
    # Lowest x over the palm boxes' corners (box corners in the hand-root frame = world when compiled alone).
    x = [(corners * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3)[0] + data.geom_xpos[g][0] for g in boxes]
    lowest = float(np.min(x))
    wrist = np.array([lowest, knuckles[1, 1], knuckles[1, 2]])
    quat = hand_frame_from_keypoints(wrist, knuckles[0], knuckles[1], knuckles[2], side)
    return PalmFrame(pos=(wrist + knuckles[1]) / 2, quat=quat, wrist=wrist, knuckles=knuckles)


OPTION_FIELDS = ("timestep", "impratio", "cone", "integrator", "solver", "iterations", "ls_iterations", "tolerance")


def hand_spec(side: str, colliders: str, option: mujoco.MjOption) -> mujoco.MjSpec:
    """The Menagerie hand with our drives, contact scheme and sites; actuators are added by the parent.

    "primitive": the 67 Menagerie boxes plus one capsule per tip (the tip meshes become visual only).
    "mesh": the 17 visual meshes and the 4 tip meshes collide, the boxes do not. MuJoCo collides meshes
    as their convex hulls, so "mesh" is not more detailed everywhere (the palm's hull is a solid block).
    Sites: `palm` (see `palm_frame`) and `tip0..3` (thumb, index, middle, ring) at `TIP_SITE_POS`."""
    if colliders not in ("primitive", "mesh"):
        raise ValueError(f"hand_colliders must be 'primitive' or 'mesh', not {colliders!r}")
    spec = mujoco.MjSpec.from_file(str(leap.hand_xml(side)))
    for name in OPTION_FIELDS:  # attach keeps the parent's options but warns about every difference
        setattr(spec.option, name, getattr(option, name))
    # The parent adds all 22 actuators per side in one order; joint sensors are redundant with qpos.
    for element in [*spec.actuators, *spec.sensors, *spec.excludes]:
        spec.delete(element)
    for joint in spec.joints:
        joint.armature, joint.frictionloss = leap.HAND_ARMATURE, leap.HAND_FRICTIONLOSS
        joint.damping = [leap.HAND_DAMPING, 0.0, 0.0]  # MuJoCo 4: linear term first
    for body in spec.bodies:
        body.gravcomp = 1.0
    contype, conaffinity = side_bits(side)
    for geom in spec.geoms:
        is_box = geom.type == mujoco.mjtGeom.mjGEOM_BOX
        collides = is_box if colliders == "primitive" else not is_box
        geom.contype, geom.conaffinity = (contype, conaffinity) if collides else (0, 0)
        geom.solref, geom.solimp = CONTACT_SOLREF, CONTACT_SOLIMP
        geom.group = COLLIDER_GROUP if is_box else VISUAL_GROUP
    for k, (body_name, tip_geom) in enumerate(zip(leap.TIP_BODIES, leap.TIP_GEOMS, strict=True)):
        body = spec.body(body_name)
        body.add_site(name=f"tip{k}", pos=leap.TIP_SITE_POS[k], size=[0.004, 0, 0], rgba=[1, 0.3, 0.2, 1], group=4)
        if colliders == "primitive":
            body.add_geom(name=f"{tip_geom}_capsule", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          size=[leap.TIP_CAPSULE_RADIUS[k], 0, 0], fromto=leap.TIP_CAPSULE_FROMTO[k],
                          contype=contype, conaffinity=conaffinity, group=COLLIDER_GROUP, density=0,
                          friction=spec.geom(tip_geom).friction, solref=CONTACT_SOLREF, solimp=CONTACT_SOLIMP)
    _add_palm_site(spec, side)
    return spec


def _add_palm_site(spec: mujoco.MjSpec, side: str) -> None:
    """The palm site in the `palm` body, placed so that its hand-root pose is `palm_frame(side)`."""
    frame = palm_frame(side)
    palm = spec.body("palm")
    rot_palm = quat_to_matrix(np.asarray(palm.quat, dtype=float))
    pos = rot_palm.T @ (frame.pos - np.asarray(palm.pos, dtype=float))
    quat = matrix_to_quat(rot_palm.T @ quat_to_matrix(frame.quat))
    palm.add_site(name="palm", pos=pos, quat=quat, size=[0.006, 0, 0], rgba=[0.2, 0.4, 1, 1], group=4)


def mount_pose(side: str, palm_rot: np.ndarray, palm_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (pos, quat) of the attach frame that puts the palm site at (`palm_pos`, `palm_rot`)."""
    frame = palm_frame(side)
    rot = palm_rot @ quat_to_matrix(frame.quat).T
    return palm_pos - rot @ frame.pos, matrix_to_quat(rot)
