import pytest
import torch

from bidexhd.sim.metrics import DEFAULT_THRESHOLDS, EpisodeMetrics
from bidexhd.sim.stages import StageTracker

T, F = True, False
FAR = 1.0


def along_x(values) -> torch.Tensor:
    """Positions (..., 3) on the x axis."""
    x = torch.as_tensor(values, dtype=torch.float32)
    return torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], dim=-1)


def feed(metrics, steps, track_length, f, track=None):
    """steps: list of (stage-1 distance left, right, track distance left, right), each a per-env list. The track
    defaults to every x̂_i at the origin, so an object at x = d is d from x̂_i whatever i its threshold tracks."""
    n = len(steps[0][0])
    track = torch.zeros(2 * n, 4, 3) if track is None else track
    for s1l, s1r, trl, trr in steps:
        metrics.update(torch.tensor(s1l), torch.tensor(s1r), along_x(trl + trr), track, track_length, f)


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
    feed(metrics, [(lr, rr, [FAR] * 5, [FAR] * 5) for lr, rr in zip(left, right, strict=True)], 4, 1)
    out = metrics.finish(torch.arange(5))
    assert out["r1@0.05"].tolist() == [0, 0, 0, 0, 0]
    assert out["r1@0.075"].tolist() == [1, 0, 0, 0, 0]
    assert out["r1@0.1"].tolist() == [1, 0, 1, 0, 1]
    assert out["r2@0.1"].tolist() == [0, 0, 0, 0, 0]  # the objects were never near the track


def tracking_script():
    """8 steps of 5 envs with l = (4, 4, 4, 4, 2), f = 2, u = 3, every threshold's hold met at the same step.

    env0: hold met at step 3 (both at x̂_0 for steps 1-3), so indices 0 1 1 2 2 3 at steps 3-8, distance (both
          sides) 0.04 0.2 0.06 0.09 0.2 0.04: the last step of each index is 0.04, 0.06, 0.2, 0.04
    env1: never holds (its track distances are small and must not count)
    env2: hold met at step 7, indices 0 1 at distance 0.01: indices 2 and 3 are never reached
    env3: like env0 but the right side is always 0.2 away from the track
    env4: like env2 with l = 2
    """
    near0 = [0.0, 0.0, 0.0, FAR, FAR, FAR, FAR, FAR]  # envs 0, 3
    near2 = [FAR, FAR, FAR, FAR, 0.0, 0.0, 0.0, FAR]  # envs 2, 4
    d0 = [0.0, 0.0, 0.04, 0.2, 0.06, 0.09, 0.2, 0.04]
    steps = []
    for t in range(8):
        stage1 = [near0[t], FAR, near2[t], near0[t], near2[t]]
        left = [d0[t], 0.0, 0.01, d0[t], 0.01]
        right = [d0[t], 0.0, 0.01, 0.2, 0.01]
        steps.append((stage1, stage1, left, right))
    return steps


def test_r2_counts_each_demo_index_once_at_its_last_step_for_several_thresholds():
    metrics = EpisodeMetrics(5, u=3)
    feed(metrics, tracking_script(), torch.tensor([4, 4, 4, 4, 2]), 2)
    assert metrics.index[2].tolist() == [3, -1, 1, 3, 1]
    out = metrics.finish(torch.arange(5))
    assert out["r2@0.05"].tolist() == pytest.approx([2 / 4, 0, 2 / 4, 0, 1])
    assert out["r2@0.075"].tolist() == pytest.approx([3 / 4, 0, 2 / 4, 0, 1])
    assert out["r2@0.1"].tolist() == pytest.approx([3 / 4, 0, 2 / 4, 0, 1])  # index 2 ended at 0.2
    assert out["r1@0.1"].tolist() == [1, 0, 1, 1, 1]


def test_finish_resets_only_the_finished_envs():
    metrics = EpisodeMetrics(5, thresholds=(0.1,), u=3)
    lengths = torch.tensor([4, 4, 4, 4, 2])
    script = tracking_script()
    feed(metrics, script[:5], lengths, 2)
    first = metrics.finish(torch.tensor([T, F, F, F, F]))  # bool mask: env0 ends after indices 0, 1 (at 0.06)
    assert first["r2@0.1"].tolist() == pytest.approx([2 / 4])
    assert metrics.elapsed[0].tolist() == [-1, -1, -1, 2, -1] and metrics.index[0, 0] == -1
    feed(metrics, script[5:], lengths, 2)
    out = metrics.finish(torch.arange(5))
    # env0 restarted mid-script, away from x̂_0 for the rest of it: its new episode never holds
    assert out["r1@0.1"].tolist() == [0, 0, 1, 1, 1]
    assert out["r2@0.1"].tolist() == pytest.approx([0, 0, 2 / 4, 0, 1])
    assert metrics.finish(torch.arange(5))["r2@0.1"].tolist() == [0, 0, 0, 0, 0]


def test_together_with_the_stage_tracker():
    """u = 2, f = 2, l = 3: the object reaches x̂_0, then follows the demo exactly except at index 1."""
    reference = torch.tensor([0.0, 0.1, 0.2])  # demo positions along one axis, x̂_0 = 0
    track = along_x(reference).expand(2, 3, 3)
    tracker, metrics = StageTracker(1, u=2, f=2), EpisodeMetrics(1, thresholds=(0.05, 0.1), u=2)
    positions = [0.5, 0.0, 0.0, 0.1, 0.03, 0.2, 0.2]
    for x in positions:
        d0 = torch.tensor([abs(x - reference[0].item())])
        tracker.update(d0 <= 0.05)
        metrics.update(d0, d0, along_x([x, x]), track, 3, 2)
        if tracker.finished(3).item():
            break
    # reach at step 3 (i = 0, on target); step 4 i = 1 at 0.1 (hit), step 5 i = 1 at 0.03 (0.07 off: the
    # last step of index 1 decides), step 6 i = 2 at 0.2 (hit, finished)
    out = metrics.finish(torch.tensor([0]))
    assert out["r1@0.05"].item() == 1.0 and out["r1@0.1"].item() == 1.0
    assert out["r2@0.05"].item() == pytest.approx(2 / 3)
    assert out["r2@0.1"].item() == pytest.approx(1.0)


def r2_on_clock(stage2, index, within, length):
    """r2 of one episode from its per-step records on one clock: demo index i is a hit if both were within at
    the last stage-2 step carrying i (the paper's definition, computed without the incremental bookkeeping)."""
    last = {}
    for s2, i, w in zip(stage2, index, within, strict=True):
        if s2:
            last[i] = w
    return sum(last.values()) / length


def test_a_stricter_threshold_tracks_on_its_own_clock():
    """ε_succ = 0.1, u = 2, f = 1, l = 4; x̂_0 = 0 and x̂_i = 0, 0.2, 0.4, 0.6 along x. The object holds 0.08 from
    x̂_0 (inside 0.1, outside 0.05) for steps 1-2, so the 0.1 clock starts at step 2; it then sits at x̂_0 for
    steps 3-4 (the 0.05 hold, met at step 4) and follows the demo one index per step on the 0.05 clock."""
    positions = [0.08, 0.08, 0.0, 0.0, 0.2, 0.4, 0.6]
    track = along_x([0.0, 0.2, 0.4, 0.6]).expand(2, 4, 3)
    tracker, metrics = StageTracker(1, u=2, f=1), EpisodeMetrics(1, thresholds=(0.05, 0.1), u=2)
    env_clock = []  # (stage2, index, within 0.05 of x̂_index) on the env's clock (the old r2@0.05)
    for x in positions:
        d0 = torch.tensor([abs(x)])
        tracker.update(d0 <= 0.1)
        metrics.update(d0, d0, along_x([x, x]), track, 4, 1)
        index = int(tracker.tracking_index(4))
        env_clock.append((bool(tracker.stage2), index, abs(x - 0.2 * index) <= 0.05))
    assert metrics.elapsed[:, 0].tolist() == [3, 5] and metrics.index[:, 0].tolist() == [3, 3]
    out = metrics.finish(torch.tensor([0]))
    # 0.05 clock: index 0 at step 4 (x = 0), 1 at step 5 (0.2), 2 at 6 (0.4), 3 at 7 (0.6): all hits
    assert out["r2@0.05"].item() == 1.0
    # 0.1 clock: index 0 at step 2 (0.08, hit), 1 at 3 (0 vs 0.2), 2 at 4 (0 vs 0.4), 3 from step 5 on (last 0.6)
    assert out["r2@0.1"].item() == pytest.approx(2 / 4)
    # on the env's (0.1) clock, as r2@0.05 used to be counted, only index 3 would be a hit
    assert r2_on_clock(*zip(*env_clock, strict=True), 4) == pytest.approx(1 / 4)


def test_a_stricter_threshold_misses_what_its_late_clock_never_reaches():
    """The episode ends when the env's (0.1) clock finishes its segment: the 0.05 clock, started 2 steps later,
    never reaches the last two indices, which count as misses though the object sat on them."""
    positions = [0.08, 0.08, 0.0, 0.0, 0.0]
    track = torch.zeros(2, 4, 3)
    tracker, metrics = StageTracker(1, u=2, f=1), EpisodeMetrics(1, thresholds=(0.05, 0.1), u=2)
    for x in positions:
        d0 = torch.tensor([abs(x)])
        tracker.update(d0 <= 0.1)
        metrics.update(d0, d0, along_x([x, x]), track, 4, 1)
        if tracker.finished(4).item():
            break
    assert tracker.step.item() == 5 and metrics.index[:, 0].tolist() == [1, 3]
    out = metrics.finish(torch.tensor([0]))
    assert out["r2@0.05"].item() == pytest.approx(2 / 4)
    assert out["r2@0.1"].item() == 1.0


def test_the_training_threshold_gives_the_numbers_of_the_env_clock():
    """Random episodes of 6 envs (different f and l) with the env's stage machine at ε_succ = 0.1 and its
    terminations: r1/r2 at 0.1 equal the old definition (r2 on the env's own clock, r1 = the env reached stage 2),
    and every threshold equals that definition on a StageTracker run at that threshold."""
    torch.manual_seed(0)
    n, u, thresholds, eps_succ = 6, 3, (0.05, 0.075, 0.1), 0.1
    f = torch.tensor([1, 2, 3, 1, 2, 1])
    length = torch.tensor([9, 5, 4, 12, 7, 1])
    reference = torch.rand(2 * n, 3)
    steps = torch.randn(2 * n, 12, 3) * 0.05
    steps[:, 0] = 0.0
    track = reference[:, None] + steps.cumsum(1)  # x̂_0 = the reference; padded past l like task_tensors
    track = torch.where((torch.arange(12)[None, :, None] < torch.cat([length, length])[:, None, None]), track,
                        track[torch.arange(2 * n), torch.cat([length, length]) - 1][:, None])
    metrics = EpisodeMetrics(n, thresholds, u)
    trackers = [StageTracker(n, u, f) for _ in thresholds]  # one per threshold: the oracle's clocks
    env_stages = StageTracker(n, u, f)
    records = [[[] for _ in range(n)] for _ in thresholds]
    env_records = [[] for _ in range(n)]  # the old definition: r2@0.1 on the env's own clock
    names = metrics.keys()
    finished, expected = {k: [] for k in names}, {k: [] for k in names}
    env_clock_r2, env_reached = [], []
    rows = torch.arange(2 * n)
    per_env_spread = torch.tensor([0.02, 0.03, 0.04, 0.05, 0.06, 0.08]).repeat(2)[:, None]  # the last rarely holds
    for _ in range(400):
        # the object wanders around the track target of the env's clock, sometimes far, sometimes close
        index = env_stages.tracking_index(length)
        goal = torch.where(torch.cat([env_stages.stage2] * 2)[:, None], track[rows, torch.cat([index, index])],
                           reference)
        spread = per_env_spread + 0.1 * (torch.rand(2 * n, 1) < 0.1)
        position = goal + torch.randn(2 * n, 3) * spread
        d0 = torch.linalg.vector_norm(position - reference, dim=1)
        env_stages.update((d0[:n] <= eps_succ) & (d0[n:] <= eps_succ))
        metrics.update(d0[:n], d0[n:], position, track, length, f)
        index = env_stages.tracking_index(length)
        d = torch.linalg.vector_norm(position - track[rows, torch.cat([index, index])], dim=1)
        for env in range(n):
            env_records[env].append((bool(env_stages.stage2[env]), int(index[env]),
                                     bool(d[env] <= eps_succ and d[n + env] <= eps_succ)))
        for k, (eps, tracker) in enumerate(zip(thresholds, trackers, strict=True)):
            tracker.update((d0[:n] <= eps) & (d0[n:] <= eps))
            i = tracker.tracking_index(length)
            d = torch.linalg.vector_norm(position - track[rows, torch.cat([i, i])], dim=1)
            for env in range(n):
                records[k][env].append((bool(tracker.stage2[env]), int(i[env]),
                                        bool(d[env] <= eps and d[n + env] <= eps)))
        done = env_stages.finished(length) | (env_stages.step >= 60)
        if done.any():
            ids = torch.nonzero(done).flatten()
            for key, values in metrics.finish(ids).items():
                finished[key] += values.tolist()
            for env in ids.tolist():
                for k, eps in enumerate(thresholds):
                    record = list(zip(*records[k][env], strict=True))
                    expected[f"r1@{eps:g}"].append(float(any(record[0])))
                    expected[f"r2@{eps:g}"].append(r2_on_clock(*record, int(length[env])))
                env_reached.append(float(env_stages.stage2[env]))
                env_clock_r2.append(r2_on_clock(*zip(*env_records[env], strict=True), int(length[env])))
                env_records[env] = []
                for k in range(len(thresholds)):
                    records[k][env] = []
            env_stages.reset(ids)
            for tracker in trackers:
                tracker.reset(ids)
    assert len(finished["r2@0.1"]) > 30
    assert 0 < sum(env_reached) < len(env_reached) and sum(env_clock_r2) > 0  # both outcomes happened
    assert finished["r1@0.1"] == env_reached
    assert finished["r2@0.1"] == pytest.approx(env_clock_r2, abs=1e-7)
    for key in names:
        assert finished[key] == pytest.approx(expected[key], abs=1e-7), key
    # the stricter thresholds did run different clocks here
    assert finished["r2@0.05"] != finished["r2@0.1"]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")
def test_runs_on_cuda():
    metrics = EpisodeMetrics(2, u=1, device="cuda")
    d = torch.tensor([0.01, 1.0], device="cuda")
    position = torch.stack([d, torch.zeros_like(d), torch.zeros_like(d)], dim=1).repeat(2, 1)
    metrics.update(d, d, position, torch.zeros(4, 2, 3, device="cuda"), torch.tensor([2, 2], device="cuda"),
                   torch.tensor([1, 1], device="cuda"))
    out = metrics.finish(torch.arange(2, device="cuda"))
    assert out["r1@0.1"].tolist() == [1.0, 0.0] and out["r2@0.1"].tolist() == [0.5, 0.0]
