"""The env-step functions written once (sim/elementwise.py): torch on a batch and the fused kernel's scalar version
of the same code give the same values, row by row, over random states that include every branch."""

import numpy as np
import pytest
import torch

from bidexhd.sim import fused_step, metrics, stages, terminations
from bidexhd.sim.reward import RewardConfig, RewardInputs, kernel_params, reward_inputs


def random_state(n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    ints = lambda low, high: torch.randint(low, high, (n,), generator=g)  # noqa: E731
    flags = lambda: torch.rand(n, generator=g) < 0.5  # noqa: E731
    return dict(consecutive=ints(0, 12), step=ints(0, 300), reach_step=ints(-1, 150), stage2=flags(),
                within=flags(), frequency=ints(1, 4), length=ints(1, 80), elapsed=ints(-1, 100), r1=flags(),
                pending=flags(), stored=ints(-1, 40), hits=ints(0, 40), index=ints(0, 40), within_track=flags())


def assert_rows_agree(torch_function, scalar_function, names, constants=(), n=400):
    s = random_state(n)
    batched = torch_function(*(s[k] for k in names), *constants)
    batched = batched if isinstance(batched, tuple) else (batched,)
    for i in range(n):
        row = scalar_function(*(s[k][i].item() for k in names), *constants)
        row = row if isinstance(row, tuple) else (row,)
        assert [np.asarray(v).item() for v in row] == [v[i].item() for v in batched], (torch_function.__name__, i)


def test_the_stage_machine_is_one_definition():
    names = ("consecutive", "step", "reach_step", "stage2", "within")
    for u, free_steps in ((10, -1), (3, -1), (10, 150)):
        assert_rows_agree(stages.stage_transition, fused_step._stage_transition, names, (u, free_steps))
    for ahead in (0, 1):
        assert_rows_agree(stages.raw_tracking_index, fused_step._raw_tracking_index,
                          ("step", "reach_step", "frequency"), (ahead,))
        assert_rows_agree(stages.tracking_index, fused_step._tracking_index,
                          ("step", "reach_step", "stage2", "frequency", "length"), (ahead,))
        assert_rows_agree(lambda *a, ahead=ahead: stages.reference_frame(*a[:3], ahead, *a[3:]),
                          lambda *a, ahead=ahead: fused_step._reference_frame(*a[:3], ahead, *a[3:]),
                          ("step", "reach_step", "stage2", "length", "frequency"))


def test_the_metric_clocks_are_one_definition():
    for u in (1, 10):
        assert_rows_agree(lambda *a, u=u: metrics.threshold_clock(*a[:4], u, *a[4:]),
                          lambda *a, u=u: fused_step._threshold_clock(*a[:4], u, *a[4:]),
                          ("consecutive", "r1", "elapsed", "within", "frequency", "length"))
    assert_rows_agree(metrics.commit_index, fused_step._commit_index,
                      ("r1", "pending", "stored", "hits", "index", "within_track"))


def test_the_stage_switch_records_its_step_once():
    """A hand-worked case: the u-th consecutive step within ε switches at that step, and a later step keeps it."""
    state = (torch.tensor([2]), torch.tensor([7]), torch.tensor([-1]), torch.tensor([False]))
    state = stages.stage_transition(*state, torch.tensor([True]), 3, -1)
    assert [v.item() for v in state] == [3, 8, 8, True]
    state = stages.stage_transition(*state, torch.tensor([False]), 3, -1)
    assert [v.item() for v in state] == [0, 9, 8, True]


@pytest.mark.parametrize("changes", [{}, {"gate": "or"}, {"quat_distance": "cosine"}, {"align_to_track": True},
                                     {"use_bonus": False}, {"align_in_stage2": False}, {"use_stage1": False}])
def test_the_reward_gates_and_masks_are_one_definition(changes):
    params, n = kernel_params(RewardConfig(**changes)), 300
    g = torch.Generator().manual_seed(1)
    uniform = lambda high: high * torch.rand(n, generator=g, dtype=torch.float64)  # noqa: E731
    inputs = dict(d_wrist=uniform(0.25), d_tips=uniform(0.9), d_ref=uniform(0.2), d_init=uniform(0.3),
                  angle=uniform(3.1), d_track=uniform(0.2), stage2=torch.rand(n, generator=g) < 0.5,
                  action_sq=uniform(1.0))
    batched = reward_inputs(params, **inputs)
    for i in range(n):
        row = fused_step._reward_inputs(params, *(v[i].item() for v in inputs.values()))
        for name, value, column in zip(RewardInputs._fields, row, batched, strict=True):
            expected = column[i].item() if isinstance(column, torch.Tensor) else column
            assert value == pytest.approx(expected, rel=1e-12), (name, i)


def test_the_early_terminations_are_one_definition():
    n, g = 400, torch.Generator().manual_seed(2)
    x, y, z = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1 for _ in range(3))
    constants = (0.1, 0.05, 0.85, 0.0, 0.3)  # table height, fall depth, reach, workspace centre
    lost = terminations.object_lost(x, y, z, *constants)
    assert 0 < int(lost.sum()) < n  # both outcomes occur
    for i in range(n):
        assert fused_step._object_lost(x[i].item(), y[i].item(), z[i].item(), *constants) == lost[i].item(), i
    distance, stage2 = torch.rand(n, generator=g, dtype=torch.float64) * 0.2, torch.rand(n, generator=g) < 0.5
    far = terminations.off_track(distance, 0.1, stage2)
    assert torch.equal(far, stage2 & (distance > 0.1))
    for i in range(n):
        assert fused_step._terminations_off_track(distance[i].item(), 0.1, stage2[i].item()) == far[i].item(), i
