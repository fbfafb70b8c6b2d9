"""Reference hand trajectories (sim/reference_hands.py) on real GRAB tasks, and the residual action mode."""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from bidexhd.sim import leap_constants as leap
from bidexhd.sim import reference_hands as rh
from bidexhd.sim import reference_poses as poses
from bidexhd.sim import reference_smoothing as smoothing
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.servo_lead import commanded, servo_lags
from bidexhd.sim.wrist_chart import hinge_rotation, identity_charts, lock_distance, with_charts
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import quat_distance
from factories import assert_fused_matches_torch, knife_taskset_file


@functools.cache
def taskset() -> TaskSet:
    """Two knife pairs of (lift, utensil, shape): all Train."""
    return TaskSet.load(knife_taskset_file(2))


@functools.cache
def reference(index: int = 0, f: int | None = None) -> rh.ReferenceHands:
    """Task `index`'s reference at f control steps per demo frame (None: the data's own rate, one row per frame)."""
    task = taskset().tasks[index]
    return rh.build_reference(build_scenes(taskset(), None, [task])[0], task, f=f)


def test_kinematic_replay_keeps_the_palms_within_the_validation_tolerance():
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    ref = reference(0)
    assert ref.valid, ref.reason
    model = with_charts(scene.model, ref.wrist_chart)  # the hinge axes its wrist angles are about
    data, quat, misses = mujoco.MjData(model), np.zeros(4), 0
    for k, row in enumerate(ref.track):  # GRAB at 50 fps and 50 Hz control: one row per demo frame
        frame = task.reference + k
        data.qpos[:] = scene.initial_qpos
        for s, side in enumerate(leap.SIDES):
            data.qpos[scene.sides[side].qpos_adr] = row[s]
        mujoco.mj_kinematics(model, data)
        for side in leap.SIDES:
            site = scene.sides[side].palm_site_id
            position = np.linalg.norm(data.site_xpos[site] - task.trajectory[f"{side}_palm_pos"][frame])
            mujoco.mju_mat2Quat(quat, data.site_xmat[site])
            rotation = quat_distance(quat, task.trajectory[f"{side}_palm_quat"][frame])
            misses += position > 0.03 or rotation > 0.5  # ReplayConfig's palm thresholds
    assert len(ref.track) == task.track_length
    assert misses / (2 * len(ref.track)) <= 0.05
    assert ref.palm_error["share_missing"] <= 0.05


def test_per_step_joint_changes_are_bounded_and_the_reference_is_whole():
    config, ref = rh.ReferenceConfig(), reference(0)
    whole = np.concatenate([ref.stage1, ref.track])
    assert np.isfinite(whole).all()
    velocity, acceleration = smoothing.rate_bounds(config, "floating")
    steps = np.diff(whole, axis=0)
    assert (np.abs(steps) <= velocity + 1e-9).all()
    assert (np.abs(np.diff(steps, axis=0)) <= 2 * acceleration + 1e-9).all()  # ×2: a joint-range clip may stop it
    # segments tile stage 1, and the episode starts at the scene's initial joints
    seg = ref.segments
    assert seg["approach"][0] == 0 and seg["approach"][1] == seg["grasp"][0] and seg["grasp"][1] == seg["carry"][0]
    assert seg["carry"][1] == len(ref.stage1)
    scene = build_scenes(taskset(), None, [taskset().tasks[0]])[0]
    for s, side in enumerate(leap.SIDES):
        np.testing.assert_allclose(ref.stage1[0, s], scene.initial_qpos[scene.sides[side].qpos_adr])


def test_the_raw_retargeting_jumps_where_the_reference_does_not():
    """Why the smoothing exists: the retargeted joints of the same task change by far more per frame."""
    from bidexhd.sim.retarget import retarget_task

    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    raw = retarget_task(scene, task).joints
    raw_step = max(np.abs(np.diff(raw[s][task.reference:], axis=0)).max() for s in leap.SIDES)
    assert raw_step > max(rh.ReferenceConfig().max_velocity)
    assert np.abs(np.diff(reference(0).track, axis=0)).max() <= max(rh.ReferenceConfig().max_velocity) + 1e-9


def test_rate_limiter_follows_and_never_overshoots_a_step():
    target = np.concatenate([np.zeros(5), np.ones(60)])[:, None]
    out = smoothing.limit_rates(target, np.array([0.1]), np.array([0.02]))
    assert out.max() <= 1.0 + 1e-9 and abs(out[-1, 0] - 1.0) < 1e-9
    assert np.abs(np.diff(out[:, 0])).max() <= 0.1 + 1e-12


def test_cache_hit_and_miss_give_identical_arrays():
    task = taskset().tasks[1]
    scene = build_scenes(taskset(), None, [task])[0]
    miss = rh.reference_hands(taskset(), task, scene)
    path = rh.cache_dir("reference_hands") / f"{rh.cache_key(taskset(), task, scene, rh.ReferenceConfig())}.npz"
    assert path.exists()
    hit = rh.reference_hands(taskset(), task, scene)
    uncached = rh.build_reference(scene, task)
    for other in (hit, uncached):
        np.testing.assert_array_equal(other.stage1, miss.stage1)
        np.testing.assert_array_equal(other.track, miss.track)
        np.testing.assert_array_equal(other.wrist_chart, miss.wrist_chart)
        assert other.segments == miss.segments and other.valid == miss.valid
    keys = {rh.cache_key(taskset(), task, scene, c) for c in (
        rh.ReferenceConfig(), rh.ReferenceConfig(grip_squeeze=0.2), rh.ReferenceConfig(wrist_chart=True),
        rh.ReferenceConfig(servo_lead=1.0), rh.ReferenceConfig(wrist_chart=True, servo_lead=1.0),
        rh.ReferenceConfig(grasp_approach="preshape"),
        rh.ReferenceConfig(grasp_approach="preshape", close_seconds=0.6))}
    assert len(keys) == 7  # every option that changes the reference changes its key


def test_the_wrist_chart_keeps_the_reference_off_the_lock_and_the_env_runs_on_it():
    """Each side's reference hinges stay at least as far from gimbal lock as on the world-aligned axes (and at least
    `chart_keep_margin` wherever the chart was turned), and the env's physics turns its hinges about the same axes."""
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    charted = rh.build_reference(scene, task, rh.ReferenceConfig(wrist_chart=True))
    world = reference(0)  # the default: world-aligned axes
    np.testing.assert_array_equal(world.wrist_chart, identity_charts())
    assert not np.allclose(charted.wrist_chart, identity_charts())  # this knife task's right hand turns near the lock
    margin = rh.ReferenceConfig().chart_keep_margin
    def distance(ref, s, chart):
        rows = np.concatenate([ref.stage1[:, s], ref.track[:, s]])
        return lock_distance(np.stack([hinge_rotation(r[3:6], chart) for r in rows]), chart[None])[0]

    for s in range(2):
        on_chart, on_world = distance(charted, s, charted.wrist_chart[s]), distance(world, s, np.eye(3))
        assert on_chart >= min(on_world, margin) - 0.05  # the smoothing moves the rotations a little
        if not np.allclose(charted.wrist_chart[s], np.eye(3)):
            assert on_world < margin
    env = residual_env(reference=rh.ReferenceConfig(wrist_chart=True))
    try:
        axes = env.physics.models[0].jnt_axis
        for s, side in enumerate(leap.SIDES):
            for k, name in enumerate(("wrist_rx", "wrist_ry", "wrist_rz")):
                np.testing.assert_allclose(axes[env.scene.model.joint(f"{leap.PREFIX[side]}{name}").id],
                                           env.wrist_charts[0, s][:, k])
        np.testing.assert_allclose(env.wrist_charts[0], charted.wrist_chart)
    finally:
        env.close()


def test_with_a_servo_lead_the_env_commands_the_led_rows_and_starts_from_the_poses():
    env = residual_env(reference=rh.ReferenceConfig(servo_lead=1.0))
    try:
        ref, lags = env.reference, servo_lags(env.scene)
        length = int(ref.stage1_length[0])
        pose = np.stack([ref.stage1_pose[0, :length].numpy(), ref.stage1_pose[2, :length].numpy()], axis=1)
        expected = commanded(pose.astype(np.float64), lags, env.scene.config.control_dt, 1.0)
        np.testing.assert_allclose(ref.stage1[0, :length].numpy(), expected[:, 0], atol=1e-5)
        np.testing.assert_allclose(ref.stage1[2, :length].numpy(), expected[:, 1], atol=1e-5)
        assert np.abs(expected - pose).max() > 0.01  # the approach moves: the commands lead it
        f = int(env.task_data.tracking_frequency[0])  # the env's clock, which its reference is built at
        np.testing.assert_allclose(ref.stage1_pose[0, :length].numpy(), reference(0, f).stage1[:, 0], atol=1e-6)
    finally:
        env.close()


def test_the_preshaped_approach_backs_off_opens_moves_straight_in_and_closes_on_the_grasp():
    """Unsmoothed rows of one side: the approach ends `preshape_standoff` back from the grasp's palm, on the line from
    the object's centre, with the flexion joints opened; the palm then moves along that line onto the grasp and
    stays while the fingers close onto the grasp's fingers; the carry and track are the human approach's."""
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    config = rh.ReferenceConfig(grasp_approach="preshape")
    retargeter = rh.Retargeter(scene, config.retarget)
    joints = retargeter.retarget(task).joints
    solver, squeeze, dt = poses.WristSolver(scene, retargeter), np.zeros(leap.SIDE_DOF), scene.config.control_dt
    flexion = rh.FLEXION - leap.WRIST_DOF
    for side in leap.SIDES:
        key = leap.HANDED_OBJECT[side]
        start = poses.start_pose(scene, side)
        centre = (start @ np.append(task.centres[f"{key}_geometric_centre"], 1.0))[:3]
        args = (scene, task, side, joints[side], solver, 1, squeeze)
        stage1, (approach_end, grasp_end), track = rh.side_reference(*args, config, rh.GraspAdjust())
        human1, (_, human_grasp_end), human_track = rh.side_reference(*args, rh.ReferenceConfig(), rh.GraspAdjust())
        palms = np.stack([solver.palm(side, row)[:3, 3] for row in stage1])
        grasp_palm = palms[grasp_end - 1]
        line = (grasp_palm - centre) / np.linalg.norm(grasp_palm - centre)
        np.testing.assert_allclose(palms[approach_end - 1], grasp_palm + config.preshape_standoff * line, atol=2e-3)
        inserting = palms[approach_end - 1 : grasp_end] - grasp_palm
        off_line = inserting - (inserting @ line)[:, None] * line
        assert np.linalg.norm(off_line, axis=1).max() < 2e-3
        closing = round(config.close_seconds / dt) + config.grip_steps  # closing, then the (here zero) squeeze
        assert np.linalg.norm(palms[grasp_end - closing : grasp_end] - grasp_palm, axis=1).max() < 2e-3
        grasp_hand = joints[side][task.reference, leap.WRIST_DOF:]
        np.testing.assert_allclose(stage1[grasp_end - 1, leap.WRIST_DOF:], grasp_hand, atol=1e-9)
        opened = grasp_hand[flexion] - stage1[approach_end - 1, leap.WRIST_DOF:][flexion]
        low = scene.sides[side].ctrl_range[leap.WRIST_DOF:, 0][flexion]
        np.testing.assert_allclose(opened, np.minimum(config.preshape_opening,
                                                      np.maximum(grasp_hand[flexion] - low, 0)), atol=1e-9)
        np.testing.assert_allclose(stage1[grasp_end:], human1[human_grasp_end:], atol=1e-6)
        np.testing.assert_allclose(track, human_track, atol=1e-6)


def test_the_grip_squeezes_once_by_grip_squeeze_and_the_tracked_fingers_keep_it():
    """The squeeze ramps over `grip_steps` to `grip_squeeze` past the grasp's fingers (a cumulative ramp once summed to
    ~4.5 × it), and the carry and the tracked segment keep that same squeeze, so the fingers do not open at the
    stage switch."""
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    config = rh.ReferenceConfig()
    retargeter = rh.Retargeter(scene, config.retarget)
    joints = retargeter.retarget(task).joints
    solver = poses.WristSolver(scene, retargeter)
    squeeze = np.zeros(leap.SIDE_DOF)
    squeeze[rh.FLEXION] = config.grip_squeeze
    for side in leap.SIDES:
        stage1, (_, grasp_end), track = rh.side_reference(scene, task, side, joints[side], solver, 1, squeeze,
                                                           config, rh.GraspAdjust())
        closed = stage1[grasp_end - 1 - config.grip_steps]
        np.testing.assert_allclose(stage1[grasp_end - 1] - closed, squeeze, atol=1e-12)
        np.testing.assert_allclose(stage1[-1, leap.WRIST_DOF:], stage1[grasp_end - 1, leap.WRIST_DOF:], atol=1e-12)
        np.testing.assert_allclose(track[0, leap.WRIST_DOF:] - joints[side][task.reference, leap.WRIST_DOF:],
                                   squeeze[leap.WRIST_DOF:], atol=1e-12)


def test_a_reference_that_cannot_be_built_is_flagged_with_empty_arrays(monkeypatch):
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    strict = rh.build_reference(scene, task, rh.ReferenceConfig(palm_position_tolerance=0.0))
    assert not strict.valid and "miss their targets" in strict.reason
    assert strict.stage1.shape == (0, 2, 22) and strict.track.shape == (0, 2, 22)

    def broken(self, task):
        raise RuntimeError("QP infeasible")

    monkeypatch.setattr(rh.Retargeter, "retarget", broken)
    failed = rh.build_reference(scene, task)
    assert not failed.valid and "QP infeasible" in failed.reason and failed.stage1.size == 0


def residual_env(**changes) -> BimanualEnv:
    config = EnvConfig(action_mode="residual", object_noise=0.0, **changes)
    return BimanualEnv(taskset(), 2, nthread=1, config=config, tasks=taskset().tasks)


def test_zero_residual_targets_are_the_reference_and_episodes_fit_the_reference():
    env = residual_env(episode_length=10)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["left"].shape[1] == env.observation_size
        first = obs["left"][0].clone()  # the env's outputs are valid through the next step only (two slots)
        ref = env.reference
        zero = {s: torch.zeros(2, 22) for s in ("left", "right")}
        switched = 0
        for _ in range(40):  # the knife tasks start within ε of x̂_0: stage 2 begins after u steps
            _, targets, _ = env.controls(zero)
            st = env.stages
            if st.stage2[0]:
                switched += 1
                row = min(int(st.step[0] - st.reach_step[0]) + 1, int(ref.track_length[0]) - 1)
                source = ref.track
            else:
                row, source = min(int(st.step[0]) + 1, int(ref.stage1_length[0]) - 1), ref.stage1
            expected = np.concatenate([source[0, row].numpy(), source[2, row].numpy()])  # env 0: rows 0 and N
            np.testing.assert_allclose(targets[0].numpy(), expected, atol=1e-6)
            env.step(zero)
        assert switched > 0
        # the observation ends with the scaled current and next reference joints
        low, span = env._low_np[:22], env._span_np[:22]
        current = first[-44:-22].numpy()
        np.testing.assert_allclose(current, 2 * (ref.stage1[0, 0].numpy() - low) / span - 1, atol=1e-5)
        needed = (ref.stage1_length + env.config.u + (env.task_data.track_length - 1) * env.task_data.tracking_frequency
                  + env.config.episode_margin)
        assert torch.equal(env.episode_limit, needed)  # raised from 10: no tracked segment is cut by the time-out
    finally:
        env.close()


def test_residual_mode_fused_and_torch_steps_agree():
    envs = [residual_env(fused_cpu_step=fused, reference_start_share=0.5) for fused in (True, False)]
    try:
        assert_fused_matches_torch(envs, steps=60, seed=3, generator_seed=1)
    finally:
        for env in envs:
            env.close()


def test_reference_state_starts_pose_the_hands_and_advance_the_clock():
    env = residual_env(reference_start_share=1.0, seed=5)
    try:
        env.reset(seed=5)
        steps = env.stages.step.clone()
        assert (steps < torch.as_tensor(env.reference.start_frames)).all()
        qpos = env.physics.qpos
        for i in range(env.num_envs):
            frame = int(steps[i])
            joints = qpos[i, env._qpos_index.numpy()]
            stage1 = env.reference.stage1_pose
            expected = np.concatenate([stage1[i, frame].numpy(), stage1[i + 2, frame].numpy()])
            np.testing.assert_allclose(joints, expected, atol=1e-5)
            assert int(env.episode_step[i]) == frame
        # objects still start at their start pose: reference starts move only the hands
        fresh = residual_env()
        fresh.reset(seed=5)
        for adr in env._object_qpos:
            np.testing.assert_allclose(qpos[:, adr:adr + 7], fresh.physics.qpos[:, adr:adr + 7])
        fresh.close()
    finally:
        env.close()


def test_evaluation_config_never_starts_from_a_reference_state(monkeypatch):
    """evaluate_checkpoint zeroes reference_start_share and the physics assist whatever the teacher trained with."""
    from bidexhd.algorithms import evaluate, policy_kinds

    seen = []

    class Stop(Exception):
        pass

    def fake_env(taskset, num_envs, **kwargs):
        seen.append((kwargs["config"].reference_start_share, kwargs["config"].assist.active))
        raise Stop

    monkeypatch.setattr(evaluate, "BimanualEnv", fake_env)
    from bidexhd.algorithms.teacher_config import TeacherConfig

    config = TeacherConfig(taskset="x.npz", env_overrides={"action_mode": "residual", "reference_start_share": 0.7,
                                                           "assist.gravity": 0.0, "assist.steps": 100})
    assert math.isclose(config.env_config().reference_start_share, 0.7) and config.env_config().assist.active
    monkeypatch.setattr(policy_kinds, "resolve_checkpoint", lambda path: Path(path))
    monkeypatch.setattr(policy_kinds, "load_checkpoint", lambda path: {"config": config.to_dict(), "modules": {},
                                                                   "iteration": 1, "env_steps": 1})
    loaded = taskset()  # before TaskSet.load is replaced: the first call loads the file
    monkeypatch.setattr(evaluate.TaskSet, "load", lambda path: loaded)
    monkeypatch.setattr(evaluate.TeacherRun, "from_checkpoint", lambda *args: None)
    cfg = dataclasses.replace(config, group=loaded.tasks[0].group)
    monkeypatch.setattr(evaluate.TeacherConfig, "from_dict", classmethod(lambda cls, data: cfg))
    with pytest.raises(Stop):
        policy_kinds.evaluate_checkpoint("run", episodes=1)
    assert seen == [(0.0, False)]


def test_a_slower_tracking_clock_slows_the_reference_and_the_env_plays_it():
    """With EnvConfig.f = 2 the tracked rows (and the human's grasp motion) are the same demonstration at two control
    steps per frame (the env's clock and its reference agree), and only a reference off the data's own rate gets a
    new cache key."""
    task = taskset().tasks[0]
    scene = build_scenes(taskset(), None, [task])[0]
    real_time, slower = reference(0), reference(0, 2)
    assert slower.valid, slower.reason
    assert len(slower.track) == 2 * (task.track_length - 1) + 1 and len(real_time.track) == task.track_length
    assert slower.segments["approach"] == real_time.segments["approach"]
    grasp = [np.diff(r.segments["grasp"])[0] for r in (real_time, slower)]
    assert grasp[1] > grasp[0]  # the human's grasp motion (frames 0 … g) plays at f too
    # frame k is row 2k; the tracked wrist slides agree to within the smoothing's reach
    slides = np.abs(slower.track[::2, :, :3] - real_time.track[:, :, :3])
    assert np.median(slides) < 0.002 and slides.max() < 0.02
    config = rh.ReferenceConfig()
    keys = [rh.cache_key(taskset(), task, scene, config, f) for f in (None, 1, 2)]
    assert keys[0] == keys[1] != keys[2]
    for changes in ({"f": 2}, {"tracking_slowdown": 1.5}):  # the public code's 1.5 rounds up to 2 at 50 Hz
        env = residual_env(**changes)
        try:
            assert torch.equal(env.reference.track_length, 2 * (env.task_data.track_length - 1) + 1)
            assert torch.equal(env.task_data.tracking_frequency, torch.full((2,), 2, dtype=torch.long))
            np.testing.assert_allclose(env.reference.track_pose[0, : len(slower.track)].numpy(), slower.track[:, 0],
                                       atol=1e-6)
        finally:
            env.close()
