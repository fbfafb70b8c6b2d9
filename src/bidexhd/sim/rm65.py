"""The RealMan RM65 6-DoF arm (the paper's arm), built from its published kinematics with capsule links.

Kinematics, joint limits, efforts and link inertials are those of the RM65 URDF shipped with the public
BiDexHD code (`assets/rm65_leap_right/rm65_leap_right_m1.urdf`, RealMan's RM65-B description):
d1 = 0.2405 m, a2 = 0.256 m, d4 = 0.210 m, d6 = 0.144 m, i.e. 0.85 m base to flange when straight and
a 0.61 m shoulder-to-flange radius, RealMan's quoted RM65 working radius. Every joint turns about its
link's z axis; joint origins are URDF `xyz` / `rpy` (R = Rz(yaw) Ry(pitch) Rx(roll)). At q = 0 the arm
is straight along its base z axis.

Mounting follows the public code: the base is turned so that base z points along world +y, i.e. at q = 0
the arm sticks out horizontally toward the table, and the base sits `arm_base_height` above the
table top (0.52 m there), so the hand starts above the far half of the table. The LEAP hand is mounted
with its palm base plate 25 mm beyond the flange, fingers continuing the arm's axis and the palm facing
down at q = 0. Reach (damped least-squares IK, tests/test_scene.py): with the palm down and the fingers
pointing forward, the palm centre reaches every height from 8 cm to 30 cm above the table over both
objects' start positions (x = ±0.2, y = 0.5); lower needs the hand tilted, and at 30 cm joint 2 is
within 0.04 rad of its limit.
Simplifications: no self-collision between links of one arm (same contact bit as its hand), links
are capsules around the joint-to-joint segments, and no motor model beyond position servos.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim.leap_hand import COLLIDER_GROUP, CONTACT_SOLIMP, CONTACT_SOLREF, side_bits

ARM_JOINTS = tuple(f"arm_joint{i}" for i in range(1, 7))
JOINT_POS = ((0, 0, 0.2405), (0, 0, 0), (0.256, 0, 0), (0, -0.21, 0), (0, 0, 0), (0, -0.144, 0))
JOINT_RPY = ((0, 0, 0), (np.pi / 2, -np.pi / 2, 0), (0, 0, np.pi / 2), (np.pi / 2, 0, 0), (-np.pi / 2, 0, 0),
             (np.pi / 2, 0, 0))
JOINT_RANGE = (3.1, 2.268, 2.355, 3.1, 2.233, 6.28)
"""Symmetric limits (rad)."""
EFFORT = (60.0, 60.0, 30.0, 10.0, 10.0, 10.0)
"""N·m, the URDF efforts; used as actuator force limits."""
# URDF inertials per link 1..6: mass, COM, (ixx, iyy, izz, ixy, ixz, iyz).
LINK_INERTIA = (
    (0.5936, (0, 0.0211, -0.0252), (1.266e-3, 1.182e-3, 5.614e-4, 0, 0, -2.112e-4)),
    (0.8642, (0.1523, 0, -0.0062), (8.915e-4, 7.338e-3, 6.979e-3, 0, 1.562e-3, 0)),
    (0.2896, (0, -0.0596, 0.0106), (6.374e-4, 1.565e-4, 6.142e-4, 0, 0, -1.446e-4)),
    (0.2394, (0, -0.0180, -0.0215), (2.859e-4, 2.627e-4, 1.199e-4, 0, 0, 4.424e-5)),
    (0.2188, (0, -0.0594, 0.0074), (3.505e-4, 1.049e-4, 3.345e-4, 0, 0, -7.824e-5)),
    (0.0649, (0.0007, -0.0004, -0.0127), (2.028e-5, 1.880e-5, 3.179e-5, -1.3e-6, 0, 0)),
)
# Capsule per link around the segment to the next joint (fromto in the link frame, radius).
LINK_CAPSULES = (
    ((0, 0, -0.2405, 0, 0, -0.06), 0.05),
    ((0.04, 0, 0, 0.216, 0, 0), 0.045),
    ((0, -0.03, 0, 0, -0.18, 0), 0.04),
    ((0, 0, -0.02, 0, 0, 0.02), 0.035),
    ((0, -0.03, 0, 0, -0.12, 0), 0.035),
    ((0, 0, -0.02, 0, 0, -0.005), 0.03),
)
# Position servos: the public code's stiffness 1000 (Isaac Gym); damping raised to about critical for
# the straight arm's inertia, and reflected rotor inertia as armature so dt 0.005 stays stable.
ARM_KP = (1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0)
ARM_KV = (60.0, 60.0, 40.0, 15.0, 15.0, 10.0)
ARM_ARMATURE = (0.1, 0.1, 0.1, 0.05, 0.05, 0.05)
FLANGE_GAP = 0.025
"""m between the flange and the hand's palm base plate (public code: palm 0.025 above link6)."""
BASE_ROT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""Base x → world z, y → world x, z → world y: the public code's base quaternion (xyzw 0.5, 0.5, 0.5, −0.5)."""


def _quat(rpy) -> np.ndarray:
    xyzw = Rotation.from_euler("xyz", rpy).as_quat()
    return np.array([xyzw[3], *xyzw[:3]])


def flange_rotation_at_zero() -> np.ndarray:
    """World rotation of link 6 at q = 0."""
    rot = BASE_ROT.copy()
    for rpy in JOINT_RPY:
        rot = rot @ Rotation.from_euler("xyz", rpy).as_matrix()
    return rot


def add_arm(spec: mujoco.MjSpec, side: str, prefix: str, base_pos: np.ndarray) -> mujoco.MjsBody:
    """Build the arm under the world body; returns link 6 (the flange), whose z is the arm axis."""
    contype, conaffinity = side_bits(side)
    base_quat = Rotation.from_matrix(BASE_ROT).as_quat()
    parent = spec.worldbody.add_body(name=f"{prefix}arm_base", pos=base_pos,
                                     quat=[base_quat[3], *base_quat[:3]], gravcomp=1.0)
    # A visual pedestal from the floor to the base (base z is world y, base x is world z).
    parent.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, fromto=[-base_pos[2], 0, -0.06, 0, 0, -0.06],
                    size=[0.06, 0, 0], contype=0, conaffinity=0, group=1, density=0, rgba=[0.3, 0.3, 0.3, 1])
    for i, name in enumerate(ARM_JOINTS):
        mass, com, inertia = LINK_INERTIA[i]
        body = parent.add_body(name=f"{prefix}arm_link{i + 1}", pos=JOINT_POS[i], quat=_quat(JOINT_RPY[i]),
                               mass=mass, ipos=com, fullinertia=inertia, explicitinertial=True, gravcomp=1.0)
        body.add_joint(name=f"{prefix}{name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=[-JOINT_RANGE[i], JOINT_RANGE[i]], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                       armature=ARM_ARMATURE[i])
        fromto, radius = LINK_CAPSULES[i]
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=fromto, size=[radius, 0, 0], density=0,
                      contype=contype, conaffinity=conaffinity, group=COLLIDER_GROUP, solref=CONTACT_SOLREF,
                      solimp=CONTACT_SOLIMP)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=fromto, size=[radius * 0.98, 0, 0], density=0,
                      contype=0, conaffinity=0, group=1, rgba=[0.85, 0.85, 0.88, 1])
        parent = body
    return parent
