"""Constants of the LEAP hand (MuJoCo Menagerie copy in the envpool assets wheel) and its floating wrist.

Geometry values are in the frame of the body named, at q = 0; "hand root" is the frame the Menagerie
file's worldbody is attached through (the `palm` body sits at (0, 0, 0.1), quat (0, 1, 0, 0) in it).
"""

from __future__ import annotations

from pathlib import Path

from bidexhd.assets.envpool_wheel import leap_hand_dir

SIDES = ("left", "right")
"""Model order of the two sides: left first, as in the public code's action layout."""
PREFIX = {"left": "lh_", "right": "rh_"}
"""Name prefix of everything attached for a side."""
HANDED_OBJECT = {"left": "object", "right": "tool"}
"""The right hand handles the tool, the left hand the target object (paper §3)."""


def hand_xml(side: str) -> Path:
    return leap_hand_dir() / f"{side}_hand.xml"


HAND_JOINTS = (
    "if_mcp", "if_rot", "if_pip", "if_dip",
    "mf_mcp", "mf_rot", "mf_pip", "mf_dip",
    "rf_mcp", "rf_rot", "rf_pip", "rf_dip",
    "th_cmc", "th_axl", "th_mcp", "th_ipl",
)
WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz")
"""Floating embodiment: slides along world x, y, z, then hinges about x, y, z (intrinsic order)."""
HAND_DOF = 16
WRIST_DOF = 6
SIDE_DOF = WRIST_DOF + HAND_DOF

TIP_BODIES = ("th_ds", "if_ds", "mf_ds", "rf_ds")
"""Fingertip bodies in the task order: thumb, index, middle, ring."""
TIP_GEOMS = ("th_tip", "if_tip", "mf_tip", "rf_tip")
# The tip points along −y of its distal body. Sites sit on the tip's axis (centre of its mesh AABB in x
# and z) 5 mm short of the most distal vertex (y = −0.050 fingers, −0.0621 thumb): a contact point on
# the pad rather than the very end, where a human fingertip keypoint would be.
TIP_SITE_POS = (
    (-0.0008, -0.0571, -0.0145),
    (-0.0008, -0.0450, 0.0146),
    (-0.0008, -0.0450, 0.0146),
    (-0.0008, -0.0450, 0.0146),
)
# Primitive stand-ins for the tip meshes: capsules along the body's y axis fitted to the mesh AABBs
# (fingers x −0.0113…0.0096, y −0.050…−0.0196, z 0.0024…0.0267; thumb y −0.0621…−0.0315,
# z −0.0266…−0.0023): radius = half the thickness, ends inset by the radius from the AABB ends.
TIP_CAPSULE_RADIUS = (0.0115, 0.011, 0.011, 0.011)
TIP_CAPSULE_FROMTO = (
    (-0.0008, -0.0506, -0.0145, -0.0008, -0.0430, -0.0145),
    (-0.0008, -0.0390, 0.0146, -0.0008, -0.0310, 0.0146),
    (-0.0008, -0.0390, 0.0146, -0.0008, -0.0310, 0.0146),
    (-0.0008, -0.0390, 0.0146, -0.0008, -0.0310, 0.0146),
)

KNUCKLE_BODIES = ("if_bs", "mf_bs", "rf_bs")
"""Index, middle and ring MCP bodies: the keypoints of the palm frame (ring stands in for the little)."""
# Palm centre (hand-root frame) as calibrated by `leap_hand.palm_frame` from the model at q = 0: the
# midpoint between the middle knuckle and the wrist point (the proximal end of the palm boxes, level
# with that knuckle). The palm frame's axes coincide with the hand-root axes to < 1e-6 on both sides.
# The left palm is not the mirror image of the right one, hence two values. Tests check these.
PALM_CENTRE = {"right": (-0.05355, 0.0224, 0.1187), "left": (-0.12915, 0.0403, 0.0922)}

# Drives. LEAP: kp of the Menagerie file; armature (rotor inertia × 288² gear ratio), damping and
# friction loss of mujoco_playground's sim-to-real LEAP model. Without the armature the fingers'
# natural frequency (≈ 460 rad/s) needs dt ≤ 0.002; with it (≈ 45 rad/s) dt 0.005 is stable.
HAND_KP = 3.0
HAND_KV = 0.0
HAND_ARMATURE = 0.00149376
HAND_DAMPING = 0.2
HAND_FRICTIONLOSS = 0.02
HAND_FORCE_LIMIT = 0.95
"""N·m: the LEAP URDF effort limit used by the public code (mujoco_playground uses 0.22)."""

# Floating wrist (grab-motions note §8): a 5 cm step settles in ≈ 0.5 s.
WRIST_SLIDE_KP, WRIST_SLIDE_KV, WRIST_SLIDE_DAMPING = 2000.0, 100.0, 20.0
WRIST_HINGE_KP, WRIST_HINGE_KV, WRIST_HINGE_DAMPING = 50.0, 5.0, 2.0
WRIST_HINGE_ARMATURE = 0.01
WRIST_SLIDE_RANGE = 0.5
"""m either side of the start pose."""
WRIST_HINGE_RANGE = 3.14159
WRIST_MASS = 0.05
"""kg of the virtual wrist body carrying the six joints (the hand adds 0.75 kg)."""
