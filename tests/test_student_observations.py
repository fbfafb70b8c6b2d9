"""Student observations: layout, point clouds on the posed surface, next-K reference positions, the K = 0 mask."""

from __future__ import annotations

import pytest
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.observation_layout import PROPRIO_SIZE, student_layout
from bidexhd.sim.student_observations import StudentObservations, split_student_observation
from bidexhd.sim.torch_rotations import quat_rotate
from bidexhd.tasks.taskset import TaskSet
from test_train_teacher import tiny_taskset_file


@pytest.fixture(scope="module")
def env():
    taskset = TaskSet.load(tiny_taskset_file())
    env = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(episode_length=50))
    env.reset(seed=0)
    zero = {s: torch.zeros(2, 22) for s in env.agents}
    for _ in range(3):
        env.step(zero)
    yield env
    env.close()


def test_layout_and_proprioception_match_the_teacher_observation(env):
    observer = StudentObservations(env, k_future=5, num_points=64, noise=0.0)
    obs = observer.observe()
    assert obs.shape == (4, observer.size) == (4, sum(size for _, size in student_layout(5, 64)))
    teacher = torch.cat([env.state()[:, : env.observation_size], env.state()[:, env.observation_size :]])
    assert torch.equal(obs[:, :63], teacher[:, :63])  # joints, velocities, wrist pose, fingertips
    assert torch.equal(obs[:, 63:PROPRIO_SIZE], env.prev_action)


def test_point_clouds_are_surface_samples_moved_by_the_object_pose(env):
    q = env.quantities()
    exact = StudentObservations(env, k_future=0, num_points=256, noise=0.0)
    _, points = split_student_observation(exact.observe(), 256)
    posed = quat_rotate(q["obj_quat"][:, None], exact.surface) + q["obj_pos"][:, None]  # (4, 4096, 3)
    nearest = torch.cdist(points, posed, compute_mode="donot_use_mm_for_euclid_dist").amin(dim=2)
    assert nearest.max() < 1e-5
    # left rows carry the target object, right rows the tool: two different clouds per env
    assert not torch.allclose(exact.surface[0], exact.surface[2])
    noisy = StudentObservations(env, k_future=0, num_points=256, noise=0.01)
    _, jittered = split_student_observation(noisy.observe(), 256)
    offset = torch.cdist(jittered, posed, compute_mode="donot_use_mm_for_euclid_dist").amin(dim=2)
    assert 0.003 < offset.median() < 0.03
    # drawn afresh every step
    assert not torch.equal(split_student_observation(noisy.observe(), 256)[1], jittered)


def test_future_positions_are_the_next_reference_positions_relative_to_the_object(env):
    observer = StudentObservations(env, k_future=5, num_points=8, noise=0.0)
    obj_pos, data = env.quantities()["obj_pos"], env.task_data
    stage1 = observer.future_positions(obj_pos)
    assert not env.stages.stage2.any()
    assert torch.allclose(stage1, (data.reference_pos - obj_pos)[:, None].expand(-1, 5, -1))
    stages, saved = env.stages, (env.stages.stage2.clone(), env.stages.reach_step.clone())
    try:
        stages.stage2[:] = True
        stages.reach_step[:] = stages.step - 2  # tracking index i = ⌈2 / f⌉ with f = 1
        index = int(stages.tracking_index(data.track_length)[0])
        last = int(data.track_length[0]) - 1
        expected = [data.track_pos[0, min(index + k, last)] - obj_pos[0] for k in range(1, 6)]
        assert torch.allclose(observer.future_positions(obj_pos)[0], torch.stack(expected))
        stages.reach_step[:] = stages.step - 10_000  # past the end: every future position is the last one
        final = data.track_pos[0, last] - obj_pos[0]
        assert torch.allclose(observer.future_positions(obj_pos)[0], final.expand(5, 3))
    finally:
        stages.stage2[:], stages.reach_step[:] = saved


def test_k_zero_masks_the_future_block(env):
    with_future = StudentObservations(env, k_future=5, num_points=16, noise=0.003, seed=7).observe()
    masked = StudentObservations(env, k_future=0, num_points=16, noise=0.003, seed=7).observe()
    assert masked.shape[1] == with_future.shape[1] - 15
    assert torch.equal(masked[:, :PROPRIO_SIZE], with_future[:, :PROPRIO_SIZE])
    assert torch.equal(masked[:, PROPRIO_SIZE:], with_future[:, PROPRIO_SIZE + 15 :])  # same points, no future
    # a K = 0 student cannot see the reference: moving it changes nothing it observes
    env.task_data.reference_pos += 0.2
    try:
        moved = StudentObservations(env, k_future=0, num_points=16, noise=0.003, seed=7).observe()
        assert torch.equal(moved, masked)
        assert not torch.equal(StudentObservations(env, k_future=5, num_points=16, noise=0.003, seed=7).observe(),
                               with_future)
    finally:
        env.task_data.reference_pos -= 0.2
