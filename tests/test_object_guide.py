"""The virtual object controller (`AssistConfig.object_stiffness`): the wrench, its fading, and what it does in the
env: tracking envs' objects are pulled along their path, stage-1 envs and evaluation get nothing."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch

from bidexhd.errors import ArgumentError
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides, without_training_aids
from bidexhd.sim.object_guide import guide_wrench
from bidexhd.sim.physics import inertia_in_body_frame
from bidexhd.sim.physics_assist import AssistConfig
from bidexhd.sim.torch_rotations import rotation_vector
from bidexhd.tasks.taskset import TaskSet
from factories import knife_taskset_file


@functools.cache
def taskset() -> TaskSet:
    return TaskSet.load(knife_taskset_file(2))


def axis_angle_quat(axis, angle: float) -> torch.Tensor:
    axis = torch.as_tensor(axis, dtype=torch.float32)
    axis = axis / torch.linalg.vector_norm(axis)
    return torch.cat((torch.tensor([math.cos(angle / 2)]), math.sin(angle / 2) * axis))


def test_rotation_vector_is_axis_times_angle_the_short_way_round():
    q = axis_angle_quat([1.0, 2.0, -0.5], 0.7)
    expected = 0.7 * torch.tensor([1.0, 2.0, -0.5]) / math.sqrt(5.25)
    torch.testing.assert_close(rotation_vector(q), expected)
    torch.testing.assert_close(rotation_vector(-q), expected)  # q and −q: the same rotation
    torch.testing.assert_close(rotation_vector(torch.tensor([1.0, 0, 0, 0])), torch.zeros(3))
    far = axis_angle_quat([0.0, 0.0, 1.0], 1.9 * math.pi)  # 342° one way is 18° the other
    torch.testing.assert_close(rotation_vector(far), torch.tensor([0.0, 0.0, -0.1 * math.pi]), atol=1e-5, rtol=0)


def wrench_at(pos_error, velocity, target_quat, inertia, scale=1.0, stiffness=200.0, damping=20.0) -> torch.Tensor:
    one = lambda x: torch.as_tensor(x, dtype=torch.float32)[None]  # noqa: E731
    return guide_wrench(pos=one([0.1, 0.2, 0.3]), quat=one([1.0, 0, 0, 0]), linear_velocity=one(velocity),
                        angular_velocity=one([0.0, 0.0, 0.0]), target_pos=one(np.add([0.1, 0.2, 0.3], pos_error)),
                        target_quat=target_quat[None], target_velocity=one([0.0, 0.0, 0.0]), mass=one(0.25),
                        inertia=one(inertia), gravity=torch.tensor([0.0, 0.0, -9.81]), scale=one(scale),
                        stiffness=stiffness, damping=damping)[0]


def test_at_its_target_the_wrench_carries_the_weight_and_nothing_else():
    still = wrench_at([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], torch.tensor([1.0, 0, 0, 0]), np.eye(3) * 1e-4)
    torch.testing.assert_close(still, torch.tensor([0.0, 0.0, 0.25 * 9.81, 0.0, 0.0, 0.0]))
    faded = wrench_at([0.05, 0.0, 0.0], [0.0, 1.0, 0.0], torch.tensor([1.0, 0, 0, 0]), np.eye(3) * 1e-4, scale=0.0)
    torch.testing.assert_close(faded, torch.zeros(6))
    half = wrench_at([0.05, 0.0, 0.0], [0.0, 1.0, 0.0], torch.tensor([1.0, 0, 0, 0]), np.eye(3) * 1e-4, scale=0.5)
    expected = 0.5 * 0.25 * torch.tensor([200 * 0.05, -20.0, 9.81])
    torch.testing.assert_close(half[:3], expected)


def test_the_torque_gives_every_object_the_same_angular_acceleration_whatever_its_inertia():
    """I⁻¹ τ = k_p θ for a long thin body whose principal axes are rotated (a scalar inertia spun the knife up)."""
    axes = axis_angle_quat([0.3, -1.0, 0.4], 1.1).numpy()
    inertia = inertia_in_body_frame(np.array([2e-5, 4e-4, 4.1e-4]), axes)
    target = axis_angle_quat([0.0, 1.0, 1.0], 0.4)
    torque = wrench_at([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], target, inertia)[3:].double()
    acceleration = torch.linalg.solve(torch.as_tensor(inertia), torque)
    torch.testing.assert_close(acceleration, 200.0 * rotation_vector(target).double(), rtol=1e-4, atol=1e-4)
    # towards the target: a rotation of +0.4 rad about z gives a positive torque about z
    turn = wrench_at([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], axis_angle_quat([0.0, 0.0, 1.0], 0.4), np.eye(3))[3:]
    torch.testing.assert_close(turn, torch.tensor([0.0, 0.0, 200 * 0.4]))


def test_the_controller_fades_linearly_and_needs_steps_to_fade_over():
    assist = AssistConfig(object_stiffness=200.0, object_steps=10)
    assert assist.object_scale(0) == 1.0 and assist.object_scale(5) == pytest.approx(0.5)
    assert assist.object_scale(10) == assist.object_scale(10_000) == 0.0
    assert AssistConfig(object_stiffness=1.0, steps=4).object_scale(2) == pytest.approx(0.5)  # falls back to steps
    assert AssistConfig().object_scale(0) == 0.0
    with pytest.raises(ArgumentError, match="object_steps"):
        AssistConfig(object_stiffness=200.0)
    config = apply_overrides(EnvConfig(), {"assist.object_stiffness": "200", "assist.object_steps": "50"})
    assert config.assist.guides_objects and not without_training_aids(config).assist.guides_objects


def run_on_track(stiffness: float, steps: int = 30, object_steps: int = 100_000, share: float = 1.0):
    """Envs started on the tracked path with the hands holding their pose; (mean object–target distance per step,
    the env)."""
    # the real-time clock (f = 1), at which the pull was measured: a slower path leaves less to pull the objects along
    config = EnvConfig(object_noise=0.0, seed=3, track_start_share=share, tracking_slowdown=1.0,
                       assist=AssistConfig(object_stiffness=stiffness, object_steps=object_steps))
    env = BimanualEnv(taskset(), 4, nthread=1, config=config, tasks=taskset().tasks)
    env.reset(seed=1)
    distances = []
    for _ in range(steps):
        scaled = (2 * (env.targets - env._low) / (env._high - env._low) - 1).clamp(-1, 1)
        env.step({"left": scaled[:, :22], "right": scaled[:, 22:]})
        index = env.stages.tracking_index(env.task_data.track_length)
        target = env.task_data.track_pos[env._rows, torch.cat((index, index))]
        distances.append(float(torch.linalg.vector_norm(env.quantities()["obj_pos"] - target, dim=1).mean()))
    return np.array(distances), env


@pytest.mark.slow
def test_the_controller_pulls_tracking_objects_along_their_path_without_blowing_up():
    free, free_env = run_on_track(0.0)
    guided, guided_env = run_on_track(200.0)
    try:
        assert guided_env.blowups == 0
        assert guided.mean() < 0.7 * free.mean()  # measured: 0.025 against 0.050 m
        assert guided_env.guide_scale == pytest.approx(1 - 29 / 100_000)  # the 30th step ran at step 29
        assert free_env.guide_scale == 0.0 and free_env.physics._qfrc is None  # off: no forces passed at all
    finally:
        free_env.close()
        guided_env.close()


@pytest.mark.slow
def test_stage_one_envs_get_no_force_and_a_faded_controller_none():
    _, env = run_on_track(200.0, steps=3, share=0.5)
    try:
        stage1 = ~env.stages.stage2.numpy()
        assert stage1.any() and not stage1.all()
        objects = [s.object_dof_adr + k for s in (env.scene.left, env.scene.right) for k in range(6)]
        forces = np.abs(env.physics._qfrc[:, objects]).sum(1)
        # the forces were set before the last step from the stages then; no env changed stage within 3 steps here
        assert (forces[stage1] == 0).all() and (forces[~stage1] > 0).all()
    finally:
        env.close()
    _, faded = run_on_track(200.0, steps=6, object_steps=3)
    try:
        assert faded.guide_scale == 0.0 and not faded.physics._qfrc.any()
    finally:
        faded.close()
