"""Grasps turned clear of the table (sim/table_clearance.py) on real GRAB knife tasks, whose placed grasps go into
it."""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import grasp_placement as placement
from bidexhd.sim import leap_constants as leap
from bidexhd.sim import reference_hands as rh
from bidexhd.sim import reference_poses as poses
from bidexhd.sim.grasp_search import GraspAdjust
from bidexhd.sim.retarget import floating_wrist
from bidexhd.sim.scene import PALM_DOWN, build_scenes
from bidexhd.sim.table_clearance import TableClearance, clearing_offset, tilts
from bidexhd.utils.rotations import matrix_to_quat
from factories import knife_taskset

CLEAR = rh.ReferenceConfig(clear_table=True)


@functools.cache
def scene_and_task(index: int = 0):
    task = knife_taskset(2).tasks[index]
    return build_scenes(knife_taskset(2), None, [task])[0], task


@functools.cache
def references(index: int = 0) -> tuple[rh.ReferenceHands, rh.ReferenceHands]:
    scene, task = scene_and_task(index)
    return rh.build_reference(scene, task), rh.build_reference(scene, task, CLEAR)


def test_tilts_start_at_the_identity_and_grow_about_horizontal_axes():
    rotations = tilts(3, np.pi / 2, 4)
    assert len(rotations) == 13 and np.allclose(rotations[0], np.eye(3))
    vectors = np.stack([Rotation.from_matrix(r).as_rotvec() for r in rotations[1:]])
    np.testing.assert_allclose(vectors[:, 2], 0.0, atol=1e-12)  # horizontal axes
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), np.repeat([np.pi / 6, np.pi / 3, np.pi / 2], 4))


def test_the_turned_grasp_clears_the_table_where_the_human_grasp_goes_into_it():
    """At the end of the grasp segment (palm on its grasp, fingers closed and squeezed) the human grasp's hand is deep
    in the table on these knife tasks; the turned grasp's unsmoothed rows keep the margin, and the smoothed
    reference (whose rate limiter trails the rows by a few millimetres) is centimetres higher than the human's."""
    scene, task = scene_and_task()
    human, cleared = references()
    assert human.valid and cleared.valid and "fallback" not in cleared.grasp
    retargeter = rh.Retargeter(scene, CLEAR.retarget)
    joints = retargeter.retarget(task).joints
    solver = poses.WristSolver(scene, retargeter)
    adjusts, _ = placement.table_cleared(scene, task, joints, solver, CLEAR)
    squeeze = np.zeros(leap.SIDE_DOF)
    squeeze[rh.FLEXION] = CLEAR.grip_squeeze
    for s, side in enumerate(leap.SIDES):
        clearance = TableClearance(scene, side)

        def lowest(rows, end, clearance=clearance):
            return min(clearance.clearance(r[: leap.WRIST_DOF], r[leap.WRIST_DOF:]) for r in rows[end - 5 : end])

        for adjust, reference, expected in ((GraspAdjust(), human, "table_clearance_m"),
                                            (adjusts[side], cleared, "cleared_m")):
            rows, (_, end), _ = rh.side_reference(scene, task, side, joints[side], solver, 1, squeeze, CLEAR, adjust)
            np.testing.assert_allclose(clearance.clearance(rows[end - 1, :6], rows[end - 1, 6:]),
                                       reference.grasp.get("table", cleared.grasp["table"])[side][expected],
                                       atol=1e-3)
        summary = cleared.grasp["table"][side]
        assert summary["table_clearance_m"] < -0.02 and summary["cleared_m"] >= CLEAR.table_margin - 1e-6
        smoothed = [lowest(ref.stage1[:, s], ref.segments["grasp"][1]) for ref in (human, cleared)]
        assert smoothed[1] > smoothed[0] + 0.02


def test_the_offset_turns_a_palm_under_the_table_about_the_centre_until_the_hand_clears():
    """`clearing_offset` returns palm⁻¹ · (turn about c) · palm, raised only by what no turn clears: the palm keeps
    its distance to c up to that lift, and the hand then clears the table by the margin."""
    scene, task = scene_and_task()
    for side in leap.SIDES:
        start = poses.start_pose(scene, side)
        centre = (start @ np.append(task.centres[f"{leap.HANDED_OBJECT[side]}_geometric_centre"], 1.0))[:3]
        palm = np.eye(4)
        palm[:3, :3], palm[:3, 3] = PALM_DOWN, centre + np.array([0.0, 0.0, -0.08])  # a palm under the table
        clearance = TableClearance(scene, side)
        hand = np.zeros(leap.HAND_DOF)

        def solve(pose, s=side):
            return floating_wrist(scene, s, pose[:3, 3], matrix_to_quat(pose[:3, :3]), np.zeros(6))

        offset, result = clearing_offset(clearance, solve, palm, [hand], centre, 0.005, tilts(6, np.pi, 12))
        turned = palm @ offset
        np.testing.assert_allclose(np.linalg.norm(turned[:3, 3] - centre), 0.08, atol=1e-9 + result["lift_m"])
        assert result["table_clearance_m"] < 0 and result["tilt_rad"] > 0
        assert result["cleared_m"] >= 0.005 - 1e-6
        np.testing.assert_allclose(clearance.clearance(solve(turned), hand), result["cleared_m"], atol=1e-9)


def test_a_turned_grasp_that_fails_its_palm_check_falls_back_to_the_human_grasp(monkeypatch):
    scene, task = scene_and_task()
    far = np.eye(4)
    far[:3, 3] = 2.0  # no wrist reaches it, so its palms miss every target

    def unreachable(*args, **kwargs):
        return {s: GraspAdjust(offset=far) for s in leap.SIDES}, {s: {"tilt_rad": 1.0} for s in leap.SIDES}

    monkeypatch.setattr(rh, "table_cleared", unreachable)
    kept = rh.build_reference(scene, task, CLEAR)
    human, _ = references()
    assert kept.valid
    np.testing.assert_array_equal(kept.stage1, human.stage1)
    assert "turned clear of the table failed the check" in kept.grasp["fallback"]
    assert "the human grasp kept" in kept.grasp["fallback"]
