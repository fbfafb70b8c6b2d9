"""Retargeting human hands to the LEAP hands and their wrist or arm with mink."""

from __future__ import annotations

import copy
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bidexhd.datasets.task_suite import build_demonstrations, load_suite
from bidexhd.sim import leap_constants as leap
from bidexhd.sim.replay import penetrations
from bidexhd.sim.retarget import RetargetConfig, Retargeter, floating_wrist, frame_errors, retarget_task
from bidexhd.sim.scene import SceneConfig, build_scene
from bidexhd.sim.wrist_chart import identity_charts, with_charts
from bidexhd.tasks.builder import build_taskset
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import quat_distance

GROUP = ("lift", "utensil", "shape")


def short_task(task, start: int, stop: int):
    """The task restricted to frames start..stop-1, key frames shifted accordingly (fast tests)."""
    task = copy.copy(task)
    task.trajectory = {key: value[start:stop] for key, value in task.trajectory.items()}
    task.reference, task.end = max(0, task.reference - start), min(stop - start - 1, task.end - start)
    return task


@pytest.fixture(scope="session")
def small_taskset(registry) -> TaskSet:
    """One GRAB task (knife lift + cylinder lift), valid for the floating hands."""
    definition = load_suite()
    groups = tuple(replace(g, pairs=g.pairs[:1]) for g in definition.groups if g.key == GROUP)
    demos, failures = build_demonstrations(replace(definition, groups=groups), registry, show_progress=False)
    assert not failures
    return build_taskset(demos, definition.name, registry, TaskBuildConfig(groups=[GROUP]), show_progress=False)


@pytest.fixture(scope="session")
def task(small_taskset):
    full = small_taskset.tasks[0]
    return short_task(full, full.reference - 4, full.reference + 20)


def scene_for(taskset, task, embodiment="floating"):
    return build_scene(taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh],
                       SceneConfig(embodiment=embodiment))


def test_retargeting_beats_zero_joints_and_respects_limits(small_taskset, task):
    scene = scene_for(small_taskset, task)
    result = retarget_task(scene, task)
    zero = {side: np.zeros_like(j) for side, j in result.joints.items()}
    pos0, _, tips0 = frame_errors(scene, task, zero)
    for side, index in scene.sides.items():
        joints = result.joints[side]
        assert joints.shape == (task.num_frames, 22)
        assert (joints >= index.ctrl_range[:, 0] - 1e-6).all() and (joints <= index.ctrl_range[:, 1] + 1e-6).all()
        assert np.median(result.palm_position_error[side]) < 0.005 < np.median(pos0[side])
        assert result.palm_rotation_error[side].max() < 0.05
        assert np.median(result.tip_error[side]) < 0.03 and np.median(result.tip_error[side]) < np.median(tips0[side])


def test_finger_contacts_keep_hands_out_of_the_objects(small_taskset, task):
    scene = scene_for(small_taskset, task)
    free = retarget_task(scene, task, RetargetConfig(avoid_collisions=False))
    kept = retarget_task(scene, task, RetargetConfig())
    deep_free, deep_kept = penetrations(scene, task, free.joints), penetrations(scene, task, kept.joints)
    assert deep_kept.mean() < 0.5 * deep_free.mean()
    assert deep_kept.max() < 0.015


@pytest.mark.parametrize("charted", [False, True])
def test_floating_wrist_is_exact_and_picks_the_nearer_branch(small_taskset, task, charted):
    """On the world-aligned hinge axes and on random charts (the physics' hinge axes turned: sim/wrist_chart.py)."""
    scene = scene_for(small_taskset, task)
    charts = Rotation.random(2, random_state=1).as_matrix() if charted else identity_charts()
    model = with_charts(scene.model, charts)
    data, quat = mujoco.MjData(model), np.zeros(4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        side = str(rng.choice(["left", "right"]))
        index = scene.sides[side]
        target_quat = rng.normal(size=4)
        target_quat /= np.linalg.norm(target_quat)
        target_pos = model.body(f"{index.prefix}wrist").pos + rng.uniform(-0.3, 0.3, 3)
        previous = rng.uniform(-3, 3, 6)
        q = floating_wrist(scene, side, target_pos, target_quat, previous, charts[leap.SIDES.index(side)])
        data.qpos[:] = 0
        data.qpos[index.qpos_adr[:6]] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mju_mat2Quat(quat, data.site_xmat[index.palm_site_id])
        np.testing.assert_allclose(data.site_xpos[index.palm_site_id], target_pos, atol=1e-9)
        assert quat_distance(quat, target_quat) < 1e-5
        a, b, c = q[3:]
        other = (np.array([a + np.pi, np.pi - b, c + np.pi]) + np.pi) % (2 * np.pi) - np.pi
        assert (np.abs(q[3:]) <= np.pi).all()
        assert np.abs(q[3:] - previous[3:]).sum() <= np.abs(other - previous[3:]).sum()


def test_arm_reaches_the_tracked_left_palm(small_taskset, task):
    scene = scene_for(small_taskset, task, "arm")
    result = Retargeter(scene).retarget(task)
    assert np.median(result.palm_position_error["left"][task.reference:]) < 0.01
    index = scene.left
    joints = result.joints["left"]
    assert (joints >= index.ctrl_range[:, 0] - 1e-6).all() and (joints <= index.ctrl_range[:, 1] + 1e-6).all()
