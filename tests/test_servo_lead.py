"""Commanded references that lead their poses by the servo lag (sim/servo_lead.py)."""

from __future__ import annotations

import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.physics import BatchedPhysics
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.servo_lead import commanded, servo_lags
from factories import knife_taskset


def _scene():
    taskset = knife_taskset(1)
    return build_scenes(taskset, None, taskset.tasks[:1])[0]


def test_the_lags_are_the_servo_gains():
    lags = servo_lags(_scene())
    slide = (leap.WRIST_SLIDE_KV + leap.WRIST_SLIDE_DAMPING) / leap.WRIST_SLIDE_KP
    hinge = (leap.WRIST_HINGE_KV + leap.WRIST_HINGE_DAMPING) / leap.WRIST_HINGE_KP
    finger = (leap.HAND_KV + leap.HAND_DAMPING) / leap.HAND_KP
    expected = np.array([slide] * 3 + [hinge] * 3 + [finger] * leap.HAND_DOF)
    np.testing.assert_allclose(lags, np.stack([expected, expected]))


def test_commands_lead_by_the_velocity_and_hold_the_last_row():
    rows = np.zeros((20, 2, 22))
    rows[:, 1, 5] = np.linspace(0, 1.9, 20)  # 0.1 rad per step
    lags = np.full((2, 22), 0.1)
    out = commanded(rows, lags, 0.02, 1.0)
    np.testing.assert_allclose(out[1:-1, 1, 5] - rows[1:-1, 1, 5], 0.1 * 0.1 / 0.02)
    np.testing.assert_array_equal(out[-1], rows[-1])  # the held row is commanded as it is
    np.testing.assert_array_equal(out[:, 0], rows[:, 0])  # joints that stand still are unchanged
    assert commanded(rows, lags, 0.02, 0.0) is rows


def test_a_led_command_follows_a_turning_wrist_where_the_pose_lags():
    """Physics: the right wrist's last hinge follows a 3 rad/s turn; commanded with the lead, its error is a small
    part of the lag it has when commanded with the pose itself."""
    scene = _scene()
    index, dt = scene.right, scene.config.control_dt
    steps = 40
    rows = np.repeat(scene.initial_qpos[np.concatenate([scene.left.qpos_adr, index.qpos_adr])]
                     .reshape(1, 2, 22), steps, 0)
    rows[:, 1, 5] += 3.0 * dt * np.arange(steps)
    errors = {}
    for lead in (0.0, 1.0):
        targets = commanded(rows, servo_lags(scene), dt, lead)
        physics = BatchedPhysics([scene.model], scene.config.substeps, 1)
        physics.set_state(np.array([0]), scene.initial_qpos[None])
        trace = []
        for k in range(steps - 1):
            ctrl = np.zeros((1, scene.model.nu))
            ctrl[0, scene.left.actuator_ids] = targets[k + 1, 0]
            ctrl[0, index.actuator_ids] = targets[k + 1, 1]
            physics.step(ctrl)
            trace.append(physics.qpos[0, index.qpos_adr[5]] - rows[k + 1, 1, 5])
        errors[lead] = np.abs(np.array(trace[steps // 2:])).mean()
    assert errors[0.0] > 0.3  # the lag: (kv + d) / kp × 3 rad/s = 0.42 rad
    assert errors[1.0] < 0.25 * errors[0.0]
