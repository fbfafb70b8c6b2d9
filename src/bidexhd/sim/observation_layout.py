"""The one definition of every observation's layout: the blocks of the policy (per side), critic and student rows.

Sizes come from `leap_constants` (joints per side, fingertips), so the torch observations, the fused CPU kernel
and the student read the same offsets; nothing else writes a block size or an offset by hand.
"""

from __future__ import annotations

from bidexhd.sim import leap_constants as leap

Layout = list[tuple[str, int]]

JOINTS = leap.SIDE_DOF
"""Joints per side (6 wrist or arm, 16 hand): the size of a joint block and of a side's action."""
NUM_TIPS = len(leap.TIP_BODIES)
"""Fingertips per hand (thumb, index, middle, ring)."""

SENSOR_BLOCKS = (("palm_pos", 3), ("palm_quat", 4), *((f"tip{t}_pos", 3) for t in range(NUM_TIPS)),
                 ("obj_pos", 3), ("obj_quat", 4), ("obj_linvel", 3), ("obj_angvel", 3))
"""Sensor blocks read per side, in this order (`scene_parts.add_sensors`); the tips follow each other."""
PROPRIO_BLOCKS = (("joint_pos", JOINTS), ("joint_vel", JOINTS), ("palm_pos", 3), ("palm_quat", 4),
                  ("fingertips", 3 * NUM_TIPS))
"""What a side knows of its own hand, at the start of the policy's and the student's rows."""
OBJECT_BLOCKS = (("obj_pos", 3), ("obj_quat", 4), ("obj_linvel", 3), ("obj_angvel", 3))
"""The side's own object's state (the teacher's privileged information)."""
FIXED_BLOCKS = (*PROPRIO_BLOCKS, *OBJECT_BLOCKS)
"""The policy row's blocks before the object identifier: the same values, in the same order, as the joints
and the sensor blocks read (`QUANTITY_BLOCKS`; the observation copies them as one run)."""
QUANTITY_BLOCKS = (("joint_pos", JOINTS), ("joint_vel", JOINTS), *SENSOR_BLOCKS, ("centre", 3))
"""A row of the state read, in both paths: the scaled joints, their velocities, the sensor blocks and the grasp
(or geometric) centre posed on the object."""
TARGET_BLOCKS = (("centre_minus_palm", 3), ("centre_minus_tips", 3 * NUM_TIPS), ("reference_minus_object", 3),
                 ("stage2", 1))
"""The optional targets block: grasp centre − palm, − each tip; reference − object; the stage-2 flag."""
TARGET_SIZE = sum(size for _, size in TARGET_BLOCKS)
REFERENCE_SIZE = 2 * JOINTS
"""Residual mode: the side's current and next reference joints, scaled like joint_pos."""


def offsets(blocks: tuple[tuple[str, int], ...] | Layout) -> dict[str, int]:
    """Block name → its first column in a row of `blocks`."""
    starts, column = {}, 0
    for name, size in blocks:
        starts[name] = column
        column += size
    return starts


def size(blocks: tuple[tuple[str, int], ...] | Layout) -> int:
    return sum(width for _, width in blocks)


SENSOR_OFFSETS = offsets(SENSOR_BLOCKS)
QUANTITY_OFFSETS = offsets(QUANTITY_BLOCKS)
QUANTITY_SIZE = size(QUANTITY_BLOCKS)
assert QUANTITY_OFFSETS["centre"] == size(FIXED_BLOCKS), "the state read no longer starts with the fixed blocks"
FINGERTIP_SENSORS = slice(SENSOR_OFFSETS["tip0_pos"], SENSOR_OFFSETS["tip0_pos"] + 3 * NUM_TIPS)
"""The fingertip positions inside a side's sensor values."""
TARGET_OFFSETS = offsets(TARGET_BLOCKS)


def policy_layout(max_objects: int, include_targets: bool, residual: bool = False) -> Layout:
    """One side's observation (the teacher's actor): fixed blocks, one-hot object id, previous action, then the
    optional targets and the residual mode's reference joints."""
    layout = [*FIXED_BLOCKS, ("obj_id", max_objects), ("prev_action", JOINTS)]
    if include_targets:
        layout.append(("targets", TARGET_SIZE))
    if residual:
        layout.append(("reference", REFERENCE_SIZE))
    return layout


def critic_layout(max_objects: int, include_targets: bool, residual: bool = False) -> Layout:
    """The shared state of MAPPO's critics and of centralised PPO: both sides' observations, left first."""
    side = policy_layout(max_objects, include_targets, residual)
    return [(f"{s}.{name}", width) for s in leap.SIDES for name, width in side]


def student_layout(k_future: int, num_points: int) -> Layout:
    """One student row: the proprioception, the previous action, K future object positions, the object cloud."""
    future = [("future", 3 * k_future)] if k_future else []
    return [*PROPRIO_BLOCKS, ("prev_action", JOINTS), *future, ("points", 3 * num_points)]


PROPRIO_SIZE = size(student_layout(0, 0))
"""A student row's size before the future positions and the cloud."""
