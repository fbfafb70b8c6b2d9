import pytest
import torch

from bidexhd.sim.stages import DEFAULT_F, DEFAULT_U, StageTracker, tracking_frequency

T, F = True, False


def run(tracker, rows):
    """Feed one (N,) condition row per step; return stage2 after each step as lists."""
    history = []
    for row in rows:
        tracker.update(torch.tensor(row))
        history.append(tracker.stage2.tolist())
    return history


def test_tracking_frequency_replays_at_real_time_or_slower():
    assert tracking_frequency(50, 30) == 2  # TACO at 50 Hz control: 25 fps playback
    assert tracking_frequency(50, 50) == 1  # GRAB: real time
    assert tracking_frequency(60, 30) == 2
    assert tracking_frequency(60, 30, slowdown=1.5) == 3  # the public code's f = 3 at 60 Hz
    assert tracking_frequency(50, 20) == 3  # 2.5 rounds up, never faster than real time
    assert tracking_frequency(30, 120) == 1  # data faster than control: at least 1
    assert tracking_frequency(50, 30) == DEFAULT_F
    assert DEFAULT_U == 10


def test_stage2_needs_u_consecutive_steps_and_a_break_resets_the_count():
    tracker = StageTracker(1, u=3, f=1)
    history = run(tracker, [[T], [T], [F], [T], [T], [T], [F]])
    assert [h[0] for h in history] == [F, F, F, F, F, T, T]  # once in stage 2, it stays
    assert tracker.reach_step.tolist() == [6]
    assert tracker.consecutive.tolist() == [0]
    assert tracker.step.tolist() == [7]


def test_envs_switch_independently():
    tracker = StageTracker(3, u=2, f=1)
    history = run(tracker, [[T, F, T], [T, T, F], [F, T, T], [F, F, T]])
    assert history == [[F, F, F], [T, F, F], [T, T, F], [T, T, T]]
    assert tracker.reach_step.tolist() == [2, 3, 4]


def test_tracking_index_is_ceil_of_steps_since_reach_over_f_clipped():
    tracker = StageTracker(1, u=1, f=3)
    tracker.update(torch.tensor([F]))
    assert tracker.tracking_index(5).tolist() == [0]  # still in stage 1
    assert not tracker.finished(5).item()
    indices, finished = [], []
    for _ in range(14):  # the first of these updates is the switch (reach_step = 2)
        tracker.update(torch.tensor([T]))
        indices.append(tracker.tracking_index(5).item())
        finished.append(tracker.finished(5).item())
    # Δt = 0 → 0; 1..3 → 1; 4..6 → 2; 7..9 → 3; 10.. → 4 = l − 1 (clipped)
    assert indices == [0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4, 4]
    assert finished == [F] * 10 + [T] * 4


def test_per_env_track_length_and_f():
    tracker = StageTracker(2, u=1, f=torch.tensor([1, 2]))
    lengths = torch.tensor([3, 10])
    seen = []
    for _ in range(5):
        tracker.update(torch.tensor([T, T]))
        seen.append(tracker.tracking_index(lengths).tolist())
    assert seen == [[0, 0], [1, 1], [2, 1], [2, 2], [2, 2]]
    assert tracker.finished(lengths).tolist() == [T, F]
    assert tracker.tracking_index(lengths).dtype == torch.long


def test_reset_restarts_only_the_given_envs():
    tracker = StageTracker(3, u=1, f=1)
    run(tracker, [[T, T, T], [T, T, T]])
    tracker.reset(torch.tensor([1]))
    assert tracker.stage2.tolist() == [T, F, T]
    assert tracker.step.tolist() == [2, 0, 2]
    assert tracker.reach_step.tolist() == [1, -1, 1]
    tracker.reset(torch.tensor([T, F, F]))  # a bool mask works too
    assert tracker.stage2.tolist() == [F, F, T]
    run(tracker, [[F, T, T]])
    assert tracker.stage2.tolist() == [F, T, T]
    assert tracker.reach_step.tolist() == [-1, 1, 1]
    assert tracker.tracking_index(10).tolist() == [0, 0, 2]


def test_free_steps_ablation_switches_after_a_fixed_number_of_steps():
    tracker = StageTracker(2, u=1, f=2, free_steps=3)
    history = run(tracker, [[T, F], [T, F], [F, F], [F, F], [F, F]])
    assert history == [[F, F], [F, F], [T, T], [T, T], [T, T]]  # the condition is ignored
    assert tracker.reach_step.tolist() == [3, 3]
    assert tracker.tracking_index(10).tolist() == [1, 1]  # Δt = 2, f = 2


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError):
        StageTracker(2, u=0)
    with pytest.raises(ValueError):
        StageTracker(2, f=torch.tensor([1, 0]))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")
def test_runs_on_cuda():
    tracker = StageTracker(2, u=1, f=2, device="cuda")
    tracker.update(torch.tensor([T, F], device="cuda"))
    tracker.update(torch.tensor([T, F], device="cuda"))
    assert tracker.tracking_index(torch.tensor([5, 5], device="cuda")).tolist() == [1, 0]
    tracker.reset(torch.tensor([0], device="cuda"))
    assert tracker.stage2.device.type == "cuda" and not tracker.stage2.any()
