"""Training aids along the tracked path: reference-state starts inside stage 2 (`track_start_share`), early termination
off the track (`track_termination`), and the training log that leaves reference-started episodes out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from bidexhd.algorithms.run_log import EpisodeStats
from bidexhd.errors import ArgumentError
from bidexhd.sim.env_config import EnvConfig, action_label, without_training_aids
from factories import assert_fused_matches_torch, hold_actions, knife_env

make_env = knife_env


@pytest.mark.parametrize("mode", ["absolute", "residual"])
def test_track_starts_pose_hands_and_objects_on_the_tracked_path(mode):
    env = make_env(track_start_share=1.0, action_mode=mode)
    try:
        env.reset(seed=1)
        st, data, ref, n = env.stages, env.task_data, env.reference, env.num_envs
        assert st.stage2.all() and (st.reach_step == 0).all()
        qpos = env.physics.qpos
        rows_seen = set()
        for i in range(n):
            j = int(st.step[i])
            f, length = int(data.tracking_frequency[i]), int(data.track_length[i])
            assert 0 <= j < (length - 1) * f
            rows_seen.add(j)
            row = min(j, int(ref.track_length[i]) - 1)
            expected = np.concatenate([ref.track[i, row].numpy(), ref.track[i + n, row].numpy()])
            np.testing.assert_allclose(qpos[i, env._qpos_index.numpy()], expected, atol=1e-5)
            index = min(-(-j // f), length - 1)
            assert int(st.tracking_index(data.track_length)[i]) == index  # the clock and the pose agree
            for side, adr in enumerate(env._object_qpos):
                np.testing.assert_allclose(qpos[i, adr:adr + 3], data.track_pos[i + side * n, index].numpy(),
                                           atol=1e-6)
                np.testing.assert_allclose(qpos[i, adr + 3:adr + 7], data.track_quat[i + side * n, index].numpy(),
                                           atol=1e-6)
        assert len(rows_seen) > 1, "every env started at the same frame"
        # the lift and approach terms measure from the task's true start, not from the posed objects
        start = torch.as_tensor(np.concatenate([env._initial_qpos[:, adr:adr + 3] for adr in env._object_qpos]),
                                dtype=torch.float32)
        torch.testing.assert_close(env.initial_obj_pos, start)
        assert env._reference_started.all()
    finally:
        env.close()


def test_reference_started_episodes_are_flagged_and_left_out_of_the_training_log():
    env = make_env(num_envs=6, track_start_share=0.5, track_termination=0.05)
    stats = EpisodeStats(env.metrics.keys())
    flagged = total = 0
    try:
        env.reset(seed=2)
        started = env._reference_started.copy()
        assert 0 < started.sum() < env.num_envs
        for _ in range(60):
            _, _, _, _, info = env.step(hold_actions(env))
            if "episode" in info:
                episode = info["episode"]
                flagged += int(episode["reference_start"].sum())
                total += len(episode["reference_start"])
                stats.add(episode)
        assert flagged > 0 and total > flagged
        assert stats.episodes == total - flagged
        assert all(len(values) == total - flagged for values in stats.values.values())
    finally:
        env.close()


def test_track_termination_ends_tracking_episodes_whose_object_left_the_path():
    """A hold policy started on the path loses it (the path moves on); with the termination those episodes end
    early, terminated, and never while the env is still in stage 1."""
    lengths = {}
    for limit in (0.0, 0.02):
        env = make_env(num_envs=4, track_start_share=1.0, track_termination=limit)
        try:
            env.reset(seed=4)
            ended = np.zeros(env.num_envs, np.int64)
            for step in range(1, 80):
                was_tracking = env.stages.stage2.clone()
                _, _, terminated, truncated, _ = env.step(hold_actions(env))
                done = (terminated["left"] | truncated["left"])[:, 0]
                if limit > 0:
                    assert not (terminated["left"][:, 0] & ~was_tracking & ~env.stages.stage2).any()
                first = done.numpy() & (ended == 0)
                ended[first] = step
            lengths[limit] = ended
        finally:
            env.close()
    # the same starts (same seed): the terminating env ends each of them no later, and some strictly earlier
    free, cut = lengths[0.0], lengths[0.02]
    assert (cut > 0).all()
    assert ((cut <= free) | (free == 0)).all() and ((cut < free) | (free == 0)).any()


def test_fused_and_torch_steps_agree_with_track_starts_and_termination():
    config = dict(track_start_share=0.6, reference_start_share=0.2, track_termination=0.04)
    envs = [make_env(num_envs=3, fused_cpu_step=fused, **config) for fused in (True, False)]
    try:
        infos = assert_fused_matches_torch(envs, steps=50, seed=5, generator_seed=2, outputs=4)
        assert sum(len(info["episode"]["task_index"]) for info in infos if "episode" in info) > 0
    finally:
        for env in envs:
            env.close()


def test_reference_starts_work_in_absolute_mode_and_evaluation_drops_every_aid():
    env = make_env(reference_start_share=1.0)
    try:
        env.reset(seed=5)
        assert env.reference is not None and (env.stages.step > 0).any()  # hands posed, clock advanced
        plain = make_env()
        assert env.observation_size == plain.observation_size  # no reference joints observed
        plain.close()
    finally:
        env.close()
    config = EnvConfig(reference_start_share=0.3, track_start_share=0.4, track_termination=0.1)
    clean = without_training_aids(config)
    assert (clean.reference_start_share, clean.track_start_share, clean.track_termination) == (0.0, 0.0, 0.0)


def test_start_shares_above_one_are_refused_with_the_field():
    with pytest.raises(ArgumentError, match=r"switch_start_share.*0.6 \+ 0.5 \+ 0.0"):
        EnvConfig(reference_start_share=0.6, track_start_share=0.5)
    with pytest.raises(ArgumentError, match="track_termination"):
        dataclasses.replace(EnvConfig(), track_termination=-1.0)


def test_track_feedforward_carries_the_wrist_targets_along_the_reference_in_stage_2():
    env = make_env(num_envs=3, track_start_share=1.0, track_feedforward=True, fused_cpu_step=False)
    try:
        env.reset(seed=6)
        ref, n = env.reference, env.num_envs
        assert torch.equal(env.feedforward_origin, env.stages.step)
        origin = env.stages.step.clone()
        actions = hold_actions(env)  # constant actions: the policy's own targets stand still
        for _ in range(3):
            _, targets, ctrl = env.controls(actions)
            expected = env.reference_next
            assert np.abs(expected).sum() > 0 and not expected[:, 6:22].any() and not expected[:, 28:].any()
            low, high = env._low_np, env._low_np + env._span_np
            np.testing.assert_allclose(ctrl[:, env._actuators], np.clip(targets.numpy() + expected, low, high),
                                       atol=1e-6)
            for i in range(n):
                if not env.stages.stage2[i]:
                    continue
                row = min(int(env.stages.step[i]) + 1, int(ref.track_length[i]) - 1)
                start = int(origin[i])
                moved = torch.cat([ref.track[i, row, :6] - ref.track[i, start, :6],
                                   ref.track[i + n, row, :6] - ref.track[i + n, start, :6]])
                np.testing.assert_allclose(expected[i, np.r_[0:6, 22:28]], moved.numpy(), atol=1e-6)
            env.step(actions)
            actions = hold_actions(env)
    finally:
        env.close()
    with pytest.raises(ArgumentError, match="track_feedforward"):
        EnvConfig(action_mode="residual", track_feedforward=True)


def test_fused_and_torch_steps_agree_with_track_feedforward():
    envs = [make_env(num_envs=3, fused_cpu_step=fused, track_start_share=0.5, track_feedforward=True)
            for fused in (True, False)]
    try:
        assert_fused_matches_torch(envs, steps=40, seed=7, generator_seed=3)
        assert np.abs(envs[1].reference_next).sum() > 0
    finally:
        for env in envs:
            env.close()


def test_evaluation_files_name_the_feedforward_as_its_own_action_mode():
    from bidexhd.report.rows import MODES

    assert action_label(EnvConfig()) == "absolute" and action_label(EnvConfig(action_mode="residual")) == "residual"
    label = action_label(EnvConfig(track_feedforward=True))
    assert label == "absolute+feedforward" and label not in MODES  # no paper row shows it as the paper's teacher
