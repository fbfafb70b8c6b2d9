import pytest
import torch

from bidexhd.sim.metrics import DEFAULT_THRESHOLDS, EpisodeMetrics
from bidexhd.sim.stages import StageTracker

T, F = True, False
FAR = 1.0


def feed(metrics, steps, track_length):
    """steps: list of (stage1 left, stage1 right, stage2, index, track left, track right), each a per-env list."""
    for s1l, s1r, stage2, index, trl, trr in steps:
        metrics.update(torch.tensor(s1l), torch.tensor(s1r), torch.tensor(stage2), torch.tensor(index),
                       torch.tensor(trl), torch.tensor(trr), track_length)


def stage1_only(left_rows, right_rows):
    n = len(left_rows[0])
    return [(lr, rr, [F] * n, [0] * n, [0.0] * n, [0.0] * n) for lr, rr in zip(left_rows, right_rows, strict=True)]


def test_keys_and_defaults():
    metrics = EpisodeMetrics(2)
    assert metrics.thresholds == DEFAULT_THRESHOLDS == (0.05, 0.075, 0.1)
    assert metrics.keys() == ["r1@0.05", "r2@0.05", "r1@0.075", "r2@0.075", "r1@0.1", "r2@0.1"]
    out = metrics.finish(torch.arange(2))
    assert sorted(out) == sorted(metrics.keys())
    assert all(v.tolist() == [0.0, 0.0] for v in out.values())


def test_r1_needs_u_consecutive_steps_with_both_within_eps():
    # env0: both 0.06 for 3 steps; env1: 0.04 twice, a break, 0.04 twice; env2: left 0.04, right 0.09 for 3
    # steps after a far one; env3: left 0.01 but right far; env4: both exactly 0.1 (inclusive)
    left = [[0.06, 0.04, FAR, 0.01, 0.1], [0.06, 0.04, 0.04, 0.01, 0.1], [0.06, 0.2, 0.04, 0.01, 0.1],
            [FAR, 0.04, 0.04, 0.01, FAR], [FAR, 0.04, FAR, 0.01, FAR]]
    right = [[0.06, 0.04, FAR, FAR, 0.1], [0.06, 0.04, 0.09, FAR, 0.1], [0.06, 0.04, 0.09, FAR, 0.1],
             [FAR, 0.04, 0.09, FAR, FAR], [FAR, 0.04, FAR, FAR, FAR]]
    metrics = EpisodeMetrics(5, u=3)
    feed(metrics, stage1_only(left, right), track_length=4)
    out = metrics.finish(torch.arange(5))
    assert out["r1@0.05"].tolist() == [0, 0, 0, 0, 0]
    assert out["r1@0.075"].tolist() == [1, 0, 0, 0, 0]
    assert out["r1@0.1"].tolist() == [1, 0, 1, 0, 1]
    assert out["r2@0.1"].tolist() == [0, 0, 0, 0, 0]  # no env ever tracked


def tracking_script():
    """8 steps of 5 envs with l = (4, 4, 4, 4, 2), indices as StageTracker gives them for f = 2.

    env0: stage 2 from step 3, indices 0 1 1 2 2 3, distance (both sides) 0.04 0.2 0.06 0.09 0.2 0.04:
          the last step of each index is 0.04, 0.06, 0.2, 0.04
    env1: never reaches stage 2 (its stage-1-only track distances are small and must not count)
    env2: stage 2 only at steps 7-8, indices 0 1 at distance 0.01: indices 2 and 3 are never reached
    env3: like env0 but the right side is always 0.2 away
    env4: like env2 with l = 2
    """
    s2 = [[F, F, F, F, F], [F, F, F, F, F]] + [[T, F, F, T, F]] * 4 + [[T, F, T, T, T]] * 2
    idx0 = [0, 0, 0, 1, 1, 2, 2, 3]
    idx2 = [0, 0, 0, 0, 0, 0, 0, 1]
    d0 = [0.0, 0.0, 0.04, 0.2, 0.06, 0.09, 0.2, 0.04]
    steps = []
    for t in range(8):
        index = [idx0[t], 0, idx2[t], idx0[t], idx2[t]]
        left = [d0[t], 0.0, 0.01, d0[t], 0.01]
        right = [d0[t], 0.0, 0.01, 0.2, 0.01]
        steps.append(([FAR] * 5, [FAR] * 5, s2[t], index, left, right))
    return steps


def test_r2_counts_each_demo_index_once_at_its_last_step_for_several_thresholds():
    metrics = EpisodeMetrics(5, u=3)
    lengths = torch.tensor([4, 4, 4, 4, 2])
    feed(metrics, tracking_script(), lengths)
    out = metrics.finish(torch.arange(5))
    assert out["r2@0.05"].tolist() == pytest.approx([2 / 4, 0, 2 / 4, 0, 1])
    assert out["r2@0.075"].tolist() == pytest.approx([3 / 4, 0, 2 / 4, 0, 1])
    assert out["r2@0.1"].tolist() == pytest.approx([3 / 4, 0, 2 / 4, 0, 1])  # index 2 ended at 0.2
    assert out["r1@0.1"].tolist() == [0, 0, 0, 0, 0]


def test_finish_resets_only_the_finished_envs():
    metrics = EpisodeMetrics(5, thresholds=(0.1,), u=3)
    lengths = torch.tensor([4, 4, 4, 4, 2])
    script = tracking_script()
    feed(metrics, script[:5], lengths)
    first = metrics.finish(torch.tensor([T, F, F, F, F]))  # bool mask: env0 ends after indices 0, 1 (at 0.06)
    assert first["r2@0.1"].tolist() == pytest.approx([2 / 4])
    feed(metrics, script[5:], lengths)
    out = metrics.finish(torch.arange(5))
    # env0 restarted mid-script: its new episode saw indices 2, 2, 3 -> index 2 missed (0.2), index 3 hit
    assert out["r2@0.1"].tolist() == pytest.approx([1 / 4, 0, 2 / 4, 0, 1])
    assert metrics.finish(torch.arange(5))["r2@0.1"].tolist() == [0, 0, 0, 0, 0]


def test_together_with_the_stage_tracker():
    """u = 2, f = 2, l = 3: the object reaches x̂_0, then follows the demo exactly except at index 1."""
    reference = torch.tensor([0.0, 0.1, 0.2])  # demo positions along one axis, x̂_0 = 0
    tracker, metrics = StageTracker(1, u=2, f=2), EpisodeMetrics(1, thresholds=(0.05, 0.1), u=2)
    positions = [0.5, 0.0, 0.0, 0.1, 0.03, 0.2, 0.2]
    for x in positions:
        d0 = torch.tensor([abs(x - reference[0].item())])
        tracker.update(d0 <= 0.05)
        index = tracker.tracking_index(3)
        d_track = (x - reference[index]).abs()
        metrics.update(d0, d0, tracker.stage2, index, d_track, d_track, 3)
        if tracker.finished(3).item():
            break
    # reach at step 3 (i = 0, on target); step 4 i = 1 at 0.1 (hit), step 5 i = 1 at 0.03 (0.07 off: the
    # last step of index 1 decides), step 6 i = 2 at 0.2 (hit, finished)
    out = metrics.finish(torch.tensor([0]))
    assert out["r1@0.05"].item() == 1.0 and out["r1@0.1"].item() == 1.0
    assert out["r2@0.05"].item() == pytest.approx(2 / 3)
    assert out["r2@0.1"].item() == pytest.approx(1.0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")
def test_runs_on_cuda():
    metrics = EpisodeMetrics(2, u=1, device="cuda")
    d = torch.tensor([0.01, 1.0], device="cuda")
    metrics.update(d, d, torch.tensor([T, T], device="cuda"), torch.tensor([0, 0], device="cuda"), d, d,
                   torch.tensor([2, 2], device="cuda"))
    out = metrics.finish(torch.arange(2, device="cuda"))
    assert out["r1@0.1"].tolist() == [1.0, 0.0] and out["r2@0.1"].tolist() == [0.5, 0.0]
