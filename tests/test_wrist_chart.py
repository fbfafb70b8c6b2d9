"""Charts of the floating wrist's hinges (sim/wrist_chart.py): the charted physics turns as the chart says, and the
chosen chart keeps an episode's rotations away from gimbal lock."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.wrist_chart import (
    IDENTITY,
    choose_chart,
    hinge_angles,
    hinge_rotation,
    identity_charts,
    lock_distance,
    with_charts,
)
from factories import knife_taskset


def test_a_charted_model_turns_the_palm_by_the_charts_rotation():
    taskset = knife_taskset(1)
    scene = build_scenes(taskset, None, taskset.tasks[:1])[0]
    charts = Rotation.random(2, random_state=7).as_matrix()
    model = with_charts(scene.model, charts)
    assert with_charts(scene.model, identity_charts()) is scene.model  # nothing copied where nothing changes
    np.testing.assert_array_equal(scene.model.jnt_axis[scene.model.joint("rh_wrist_rx").id], [1, 0, 0])
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for s, side in enumerate(leap.SIDES):
        index = scene.sides[side]
        data.qpos[:] = scene.initial_qpos
        mujoco.mj_kinematics(model, data)
        start = data.site_xmat[index.palm_site_id].reshape(3, 3).copy()
        np.testing.assert_allclose(start, np.asarray(_palm(scene.model, scene, index)), atol=1e-12)  # q = 0 unchanged
        for _ in range(5):
            angles = rng.uniform(-3, 3, 3)
            data.qpos[index.qpos_adr[3:6]] = angles
            mujoco.mj_kinematics(model, data)
            np.testing.assert_allclose(data.site_xmat[index.palm_site_id].reshape(3, 3),
                                       hinge_rotation(angles, charts[s]) @ start, atol=1e-9)
            solutions = hinge_angles(hinge_rotation(angles, charts[s]), charts[s])
            for solution in solutions:  # both Euler solutions make the same rotation
                np.testing.assert_allclose(hinge_rotation(solution, charts[s]), hinge_rotation(angles, charts[s]),
                                           atol=1e-9)


def _palm(model, scene, index):
    data = mujoco.MjData(model)
    data.qpos[:] = scene.initial_qpos
    mujoco.mj_kinematics(model, data)
    return data.site_xmat[index.palm_site_id].reshape(3, 3)


def test_the_chosen_chart_moves_the_lock_away_and_far_episodes_keep_the_world_axes():
    # a palm turning from palm-down to facing the other hand and beyond: through the world chart's lock (90° about y)
    angles = np.stack([np.linspace(0, 0.6, 40), np.linspace(0, 1.8, 40), np.zeros(40)], axis=1)
    turns = Rotation.from_euler("XYZ", angles)
    rotations = turns.as_matrix()
    assert lock_distance(rotations, IDENTITY[None])[0] < 0.05
    chart = choose_chart(rotations, keep_margin=0.6)
    assert lock_distance(rotations, chart[None])[0] > 0.6
    middle = np.array([hinge_angles(r, chart)[0, 1] for r in rotations])
    assert np.abs(middle).max() < np.pi / 2 - 0.6
    # an episode that stays within 0.5 rad of palm-down keeps the world-aligned chart (the default suite's knives)
    calm = Rotation.from_rotvec(np.random.default_rng(1).uniform(-0.3, 0.3, (30, 3))).as_matrix()
    np.testing.assert_array_equal(choose_chart(calm, keep_margin=0.6), IDENTITY)
    # the start (no turn) is never near a lock, whatever the chart
    charts = Rotation.random(50, random_state=2).as_matrix()
    np.testing.assert_allclose(lock_distance(IDENTITY[None], charts), np.pi / 2)


def test_hinge_angles_of_a_stack_are_each_rotations_both_solutions():
    chart = Rotation.random(random_state=5).as_matrix()
    rotations = Rotation.random(7, random_state=6).as_matrix().reshape(7, 3, 3)
    stacked = hinge_angles(rotations, chart)
    assert stacked.shape == (7, 2, 3)
    for rotation, both in zip(rotations, stacked, strict=True):
        np.testing.assert_array_equal(both, hinge_angles(rotation, chart))
        for angles in both:  # each solution makes the same rotation, the second within ±π
            np.testing.assert_allclose(hinge_rotation(angles, chart), rotation, atol=1e-9)
        assert np.abs(both[1]).max() <= np.pi
    assert hinge_angles(rotations[:2].reshape(2, 1, 3, 3), chart).shape == (2, 1, 2, 3)
