"""Starts from the teacher's own stage switches (`switch_start_share`, sim/switch_starts.py): the pool keeps the
state of every training env that switches to stage 2, and a share of resets restarts from one of its task's."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import torch

from bidexhd.errors import ArgumentError
from bidexhd.sim.env_config import EnvConfig, without_training_aids
from bidexhd.sim.switch_starts import SwitchStatePool
from factories import assert_fused_matches_torch, fused_and_torch, hold_actions, knife_env

make_env = knife_env


def test_the_pool_keeps_the_latest_states_per_task_and_draws_only_those():
    pool = SwitchStatePool(num_tasks=2, capacity=2, nq=3, nv=2, target_width=4, action_width=4)
    assert not pool.available(np.array([0, 1])).any()
    for value in (1.0, 2.0, 3.0):  # the third overwrites the first
        pool.record(np.array([1]), np.full((1, 3), value), np.full((1, 2), value), np.full((1, 4), value),
                    np.full((1, 4), -value))
    assert pool.available(np.array([0, 1])).tolist() == [False, True] and pool.count.tolist() == [0, 3]
    qpos, qvel, targets, actions = pool.draw(np.ones(200, np.int64), np.random.default_rng(0))
    assert set(qpos[:, 0].tolist()) == {2.0, 3.0}
    np.testing.assert_array_equal(qvel[:, 0], qpos[:, 0])
    np.testing.assert_array_equal(targets[:, 0], qpos[:, 0])
    np.testing.assert_array_equal(actions[:, 0], -qpos[:, 0])


def test_a_reset_restarts_in_stage_2_from_a_switch_of_the_same_task():
    env = make_env(switch_start_share=1.0)
    try:
        env.reset(seed=1)
        assert not env.stages.stage2.any()  # nothing recorded yet: true starts
        initial = env.physics.qpos.copy()
        seen = None
        for _ in range(80):
            before = env.stages.stage2.clone()
            env.step(hold_actions(env))
            new = torch.nonzero(env.stages.stage2 & ~before).flatten()
            if len(new):
                i = int(new[0])
                seen = (i, env.physics.qpos[i].copy(), env.physics.qvel[i].copy(), env.targets[i].clone(),
                        env.prev_action[[i, i + env.num_envs]].clone())
                break
        assert seen is not None, "holding still never switched on the knife tasks"
        i, qpos, qvel, targets, actions = seen
        np.testing.assert_allclose(qvel, env._switch_pool.qvel[int(env.task_data.task_index[i])][
            np.abs(env._switch_pool.qpos[int(env.task_data.task_index[i])] - qpos).max(axis=1).argmin()], atol=1e-9)
        task = int(env.task_data.task_index[i])
        assert env._switch_pool.count[task] >= 1
        pool = env._switch_pool
        held = slice(0, min(int(pool.count[task]), pool.capacity))
        assert np.abs(pool.qpos[task, held] - qpos).max(axis=1).min() < 1e-9  # the switch's state was kept
        twin = next(j for j in range(env.num_envs) if j != i and int(env.task_data.task_index[j]) == task)
        env._reset_envs(np.array([twin]))
        slot = int(np.abs(pool.qpos[task, held] - env.physics.qpos[twin]).max(axis=1).argmin())
        np.testing.assert_allclose(env.physics.qpos[twin], pool.qpos[task, slot], atol=1e-9)
        np.testing.assert_allclose(env.physics.qvel[twin], pool.qvel[task, slot], atol=1e-9)
        torch.testing.assert_close(env.targets[twin], torch.from_numpy(pool.targets[task, slot]))
        torch.testing.assert_close(env.prev_action[[twin, twin + env.num_envs]].flatten(),
                                   torch.from_numpy(pool.actions[task, slot]))
        if slot == int(np.abs(pool.qpos[task, held] - qpos).max(axis=1).argmin()):
            torch.testing.assert_close(env.targets[twin], targets)
            torch.testing.assert_close(env.prev_action[[twin, twin + env.num_envs]], actions)
        assert bool(env.stages.stage2[twin]) and int(env.stages.step[twin]) == 0
        assert env._reference_started[twin]  # the training log leaves it out
        other = next(j for j in range(env.num_envs) if int(env.task_data.task_index[j]) != task)
        if env._switch_pool.count[int(env.task_data.task_index[other])] == 0:  # no state of its task yet
            env._reset_envs(np.array([other]))
            np.testing.assert_allclose(env.physics.qpos[other], initial[other], atol=1e-9)
            assert not env.stages.stage2[other] and not env._reference_started[other]
    finally:
        env.close()


def test_starts_inside_stage_2_are_not_recorded_as_switches():
    with contextlib.closing(make_env(track_start_share=0.5, switch_start_share=0.5)) as env:
        env.reset(seed=2)
        assert env.stages.stage2.any()
        env.step(hold_actions(env))
        assert env._switch_pool.count.sum() == 0  # those envs were in stage 2 already: no switch of their own


def test_fused_and_torch_steps_agree_with_switch_starts():
    # at the real-time clock the knife tasks' episodes end inside the 60 steps, so switches are recorded and reused
    with fused_and_torch(make_env, num_envs=4, switch_start_share=0.7, tracking_slowdown=1.0) as envs:
        infos = assert_fused_matches_torch(envs, steps=60, seed=5, generator_seed=2, outputs=4)
        assert sum(len(info["episode"]["task_index"]) for info in infos if "episode" in info) > 0
        assert envs[0]._switch_pool.count.tolist() == envs[1]._switch_pool.count.tolist()


def test_evaluation_drops_switch_starts_and_the_shares_are_checked():
    assert without_training_aids(EnvConfig(switch_start_share=0.5)).switch_start_share == 0.0
    with pytest.raises(ArgumentError, match="switch_start_share"):
        EnvConfig(track_start_share=0.5, switch_start_share=0.6)
    with pytest.raises(ArgumentError, match="switch_start_capacity"):
        EnvConfig(switch_start_share=0.5, switch_start_capacity=0)
