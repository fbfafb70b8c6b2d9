"""One observation layout: the env's rows, the fused kernel's offsets and the student's rows all follow it."""

from __future__ import annotations

from bidexhd.sim import fused_step
from bidexhd.sim import leap_constants as leap
from bidexhd.sim.observation_layout import (
    FIXED_BLOCKS,
    JOINTS,
    PROPRIO_SIZE,
    TARGET_SIZE,
    critic_layout,
    offsets,
    policy_layout,
    size,
    student_layout,
)


def test_sizes_come_from_the_hand():
    assert JOINTS == len(leap.WRIST_JOINTS) + len(leap.HAND_JOINTS) == 22
    layout = dict(policy_layout(64, include_targets=True, residual=True))
    assert layout["fingertips"] == 3 * len(leap.TIP_BODIES) and layout["prev_action"] == JOINTS
    assert layout["targets"] == TARGET_SIZE == 3 + 3 * len(leap.TIP_BODIES) + 3 + 1
    assert layout["reference"] == 2 * JOINTS


def test_the_paper_observation_and_the_optional_blocks():
    paper = policy_layout(64, include_targets=False)
    assert size(paper) == 181 - TARGET_SIZE  # docs/simulation.md: 181 numbers with the defaults (targets on)
    assert size(policy_layout(64, include_targets=True)) == 181
    assert [name for name, _ in paper][-2:] == ["obj_id", "prev_action"]


def test_the_critic_sees_both_sides_policy_rows_left_first():
    side = policy_layout(10, include_targets=True)
    critic = critic_layout(10, include_targets=True)
    assert size(critic) == 2 * size(side)
    assert critic[0][0] == "left.joint_pos" and critic[len(side)][0] == "right.joint_pos"


def test_the_student_row_starts_with_the_teachers_proprioception():
    student = student_layout(5, 64)
    assert student[: len(FIXED_BLOCKS) - 4] == list(FIXED_BLOCKS[:-4])  # everything but the object state
    assert PROPRIO_SIZE == 85 and offsets(student)["future"] == PROPRIO_SIZE
    assert size(student) == PROPRIO_SIZE + 3 * 5 + 3 * 64


def test_the_fused_kernel_and_the_observation_rows_read_their_offsets_from_the_layout():
    from bidexhd.sim import observations

    assert fused_step.JOINTS == JOINTS and size(FIXED_BLOCKS) == fused_step.CENTRE == observations.FIXED
    assert (observations.T_PALM, observations.T_TIPS, observations.T_REFERENCE, observations.T_STAGE2) == (0, 3, 15, 18)


def test_the_env_and_the_skrl_views_size_their_rows_from_the_layout():
    from bidexhd.algorithms.env_adapters import CentralisedEnv, MultiAgentEnv
    from bidexhd.sim.env import BimanualEnv
    from bidexhd.tasks.taskset import TaskSet
    from factories import knife_taskset_file

    env = BimanualEnv(TaskSet.load(knife_taskset_file(2)), 2, nthread=1)
    try:
        assert env.layout == policy_layout(env.config.max_objects, env.config.include_targets)
        assert env.critic_size == 2 * env.observation_size == size(critic_layout(env.config.max_objects, True))
        assert MultiAgentEnv(env, shared_state=True).state_spaces["left"].shape == (env.critic_size,)
        assert CentralisedEnv(env).observation_space.shape == (env.critic_size,)
        obs, _ = env.reset(seed=0)
        assert obs["left"].shape == (2, env.observation_size)
    finally:
        env.close()
