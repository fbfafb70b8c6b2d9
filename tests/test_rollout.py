"""Recorded rollouts: what `bidexhd rollout` stores, that it reloads without pickle, refuses another task set,
and renders to a captioned video with reference markers without simulating again."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from bidexhd.algorithms.rollout import Recording, record_rollout
from bidexhd.algorithms.rollout_policy import baseline_policy
from bidexhd.cli.main import main
from bidexhd.sim.reward import TERM_KEYS
from bidexhd.tasks.taskset import TaskSet
from test_train_teacher import tiny_taskset_file

REWARD_TERMS = sorted(TERM_KEYS)


@functools.cache
def replay_recording() -> Recording:
    """The open-loop replay of the first Train task with the pre-shaped grasp approach: it reaches stage 2 on this
    task (r1@0.1 = 1; the human approach's replay tips the cup over)."""
    taskset = TaskSet.load(tiny_taskset_file())
    policy = baseline_policy("replay", overrides={"reference.grasp_approach": "preshape"})
    return record_rollout(policy, tiny_taskset_file(), taskset.select(split="train")[0].task_id)


def test_a_recording_holds_every_step_of_the_episode(tmp_path):
    recording = replay_recording()
    a, m = recording.arrays, recording.manifest
    length = int(a["lengths"][0])
    assert recording.episodes == 1 and length > 50 and a["qpos"].shape[:2] == (1, length)
    assert m["policy"] == "replay" and m["fps"] == 50.0 and m["split"] == "train"
    assert recording.reward_terms == REWARD_TERMS and a["reward.r_total"].shape == (1, length, 2)
    assert m["episode_metrics"][0]["r1@0.1"] == 1.0 and a["stage2"][0].any() and not a["stage2"][0, 0]
    assert a["r1"][0, -1, -1] and not a["r1"][0, 0].any()  # the hold at ε 0.1 is met during the episode
    # the reference pose is x̂_0 in stage 1 and moves along the tracked segment in stage 2
    task = TaskSet.load(tiny_taskset_file()).task(m["task_id"])
    np.testing.assert_allclose(a["reference_pos"][0, 0, 1], task.trajectory["tool_pos"][task.reference])
    tracked = a["tracking_index"][0][a["stage2"][0]]
    assert tracked.max() > 0
    np.testing.assert_allclose(a["reference_pos"][0, -1, 1], task.trajectory["tool_pos"][task.reference + tracked[-1]])

    loaded = Recording.load(recording.save(tmp_path / "replay.npz"))
    assert loaded.manifest["taskset_hash"] == m["taskset_hash"]
    for key, values in recording.arrays.items():
        np.testing.assert_array_equal(loaded.arrays[key], values)


def test_episodes_and_max_steps():
    taskset = TaskSet.load(tiny_taskset_file())
    recording = record_rollout(baseline_policy("hold"), tiny_taskset_file(), taskset.select()[0].task_id, episodes=2,
                               max_steps=15, seed=3)
    assert recording.arrays["qpos"].shape[:2] == (2, 16) and recording.arrays["lengths"].tolist() == [16, 16]
    assert recording.manifest["episode_metrics"] == [None, None]  # not finished within 15 steps
    # each episode has its own reset noise
    assert not np.allclose(recording.arrays["qpos"][0, 0], recording.arrays["qpos"][1, 0])


def test_another_task_set_or_file_is_refused(tmp_path):
    recording = replay_recording()
    other = TaskSet.load(tiny_taskset_file())
    other.tasks = other.tasks[1:]
    path = other.save(tmp_path / "other.npz")
    with pytest.raises(ValueError, match=f"recorded on task set {tiny_taskset_file()}.*not on {path}"):
        recording.check_taskset(TaskSet.load(path), path)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"bad\.npz: not a readable rollout file"):
        Recording.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "pickled.npz", manifest=np.array([{"format": "x"}], dtype=object))
    with pytest.raises(ValueError, match=r"pickled\.npz: not a readable rollout file"):
        Recording.load(tmp_path / "pickled.npz")  # object arrays need pickle: refused


def test_rendered_rollout_has_markers_and_a_caption(tmp_path):
    from bidexhd.report.rollout_video import render_rollout

    recording = replay_recording()
    taskset = TaskSet.load(tiny_taskset_file())
    video = render_rollout(recording, taskset, tmp_path / "replay.mp4", width=96, height=72, max_frames=3)
    assert video.path.suffix == ".mp4" and video.path.stat().st_size > 500 and video.frames == 3
    assert video.caption.startswith(f"{recording.manifest['task_id']} · Train · replay · r1 = 1.00")
    from PIL import Image

    poster = np.asarray(Image.open(video.poster))
    assert poster.shape == (72, 96, 3)
    assert (poster[:4].astype(int).sum(axis=2) < 120).mean() > 0.5  # the caption's dark strip
    assert poster.astype(float).var() > 100


def test_cli_records_and_renders(tmp_path, capsys):
    task_id = TaskSet.load(tiny_taskset_file()).select()[0].task_id
    out = tmp_path / "hold.npz"
    assert main(["rollout", "--baseline", "hold", "--taskset", str(tiny_taskset_file()), "--task", task_id,
                 "--max-steps", "5", "--out", str(out)]) == 0
    assert Recording.load(out).arrays["qpos"].shape[1] == 6
    assert main(["render", "--rollout", str(out), "--out", str(tmp_path / "hold.gif"), "--width", "64", "--height",
                 "48", "--max-frames", "2"]) == 0
    assert (tmp_path / "hold.gif").stat().st_size > 100
    assert main(["rollout", "--baseline", "hold", "--task", task_id, "--out", str(out)]) == 2
    assert "--taskset is required with --baseline" in capsys.readouterr().err
    assert main(["rollout", "--baseline", "hold", "--taskset", str(tiny_taskset_file()), "--task", "nope",
                 "--out", str(out)]) == 2
    assert "no task 'nope'" in capsys.readouterr().err


def test_cli_baseline_env_overrides_reach_the_rollout(tmp_path, capsys):
    task_id = TaskSet.load(tiny_taskset_file()).select(split="train")[0].task_id
    common = ["rollout", "--baseline", "replay", "--taskset", str(tiny_taskset_file()), "--task", task_id,
              "--max-steps", "40"]
    assert main([*common, "--out", str(tmp_path / "human.npz")]) == 0
    assert main([*common, "--env", "reference.grasp_approach=preshape", "--out", str(tmp_path / "pre.npz")]) == 0
    human, pre = (Recording.load(tmp_path / f"{n}.npz").arrays["qpos"] for n in ("human", "pre"))
    assert np.abs(human[:, -1] - pre[:, -1]).max() > 0.01  # another approach: the hands are elsewhere by step 40
    assert main([*common, "--env", "reference.grasp_approach=sideways", "--out", str(tmp_path / "x.npz")]) == 2
    assert "'sideways' is not one of 'human', 'preshape'" in capsys.readouterr().err
    assert main(["rollout", "--checkpoint", str(tmp_path), "--env", "episode_length=9", "--task", task_id,
                 "--out", str(tmp_path / "x.npz")]) == 2
    assert "--env applies to --baseline only" in capsys.readouterr().err
