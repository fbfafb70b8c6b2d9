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
                  action_sq=uniform(1.0), object_speed=uniform(0.5))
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


def random_vectors(n: int, width: int, seed: int) -> torch.Tensor:
    return torch.randn(n, width, generator=torch.Generator().manual_seed(seed))


def unit_quaternions(n: int, seed: int) -> torch.Tensor:
    q = random_vectors(n, 4, seed)
    return q / torch.linalg.vector_norm(q, dim=1, keepdim=True)


def test_the_vector_maths_is_one_definition_and_right():
    """distance, rotation angle, posed point and joint scaling: torch batch against compiled row, and each against
    an independent definition (torch's norm, MuJoCo's quaternion maths)."""
    import mujoco

    from bidexhd.sim import vector_math

    n = 200
    a, b, v = random_vectors(n, 3, 1), random_vectors(n, 3, 2), random_vectors(n, 3, 3)
    qa, qb = unit_quaternions(n, 4), unit_quaternions(n, 5)
    d = vector_math.distances(a, b)
    torch.testing.assert_close(d, torch.linalg.vector_norm(a - b, dim=1))
    angle = vector_math.rotation_angles(qa, qb)
    posed = vector_math.posed_points(a, qa, v)
    for i in range(n):
        row = [float(x) for x in (*a[i], *b[i])]
        assert fused_step._distance(*row) == pytest.approx(d[i].item(), rel=1e-5)
        quats = [float(x) for x in (*qa[i], *qb[i])]
        assert fused_step._rotation_angle(*quats) == pytest.approx(angle[i].item(), rel=1e-4, abs=1e-5)
        relative = np.empty(4)
        mujoco.mju_negQuat(relative, qa[i].double().numpy())
        mujoco.mju_mulQuat(relative, relative, qb[i].double().numpy())
        velocity = np.empty(3)
        mujoco.mju_quat2Vel(velocity, relative, 1.0)  # axis × angle of the relative rotation, the short way round
        assert angle[i].item() == pytest.approx(np.linalg.norm(velocity), rel=1e-4, abs=1e-5)
        rotated = np.empty(3)
        mujoco.mju_rotVecQuat(rotated, v[i].double().numpy(), qa[i].double().numpy())
        np.testing.assert_allclose(posed[i].numpy(), a[i].numpy() + rotated, rtol=1e-5, atol=1e-5)
        point = fused_step._posed_point(*(float(x) for x in (*a[i], *qa[i], *v[i])))
        np.testing.assert_allclose(point, posed[i].numpy(), rtol=1e-5, atol=1e-5)
    low, span = torch.tensor([-1.0, 0.0, 0.5]), torch.tensor([2.0, 1.0, 0.25])
    assert vector_math.scaled_joint(low, low, span).tolist() == [-1.0] * 3
    assert vector_math.scaled_joint(low + span, low, span).tolist() == [1.0] * 3
    assert fused_step._scaled_joint(0.625, 0.5, 0.25) == 0.0


@pytest.mark.parametrize("include_targets", [False, True])
def test_the_observation_row_is_one_definition(include_targets):
    """observations.write_observation on every row at once (torch) and compiled row by row give equal rows, and the
    blocks land where observation_layout puts them."""
    from bidexhd.sim import observation_layout as layout
    from bidexhd.sim.observations import quantity_views, write_observation

    rows, objects = 6, 5
    q = random_vectors(rows, layout.QUANTITY_SIZE, 7)
    onehot = torch.nn.functional.one_hot(torch.tensor([0, 3, 1, 4, 2, 0]), objects).float()
    prev_action, aim = random_vectors(rows, layout.JOINTS, 8), random_vectors(rows, 3, 9)
    stage2 = torch.tensor([True, False, True, False, False, True])
    size = layout.size(layout.policy_layout(objects, include_targets))
    batched = torch.full((rows, size), np.nan)
    write_observation(batched, slice(None), q, onehot, prev_action, aim, stage2, include_targets)
    compiled = np.full((rows, size), np.nan, np.float32)
    for row in range(rows):
        fused_step._write_observation(compiled, row, q.numpy(), onehot.numpy(), prev_action.numpy(), aim.numpy(),
                                      stage2.numpy(), include_targets)
    assert torch.equal(batched, torch.from_numpy(compiled))
    starts = layout.offsets(layout.policy_layout(objects, include_targets))
    views = quantity_views(q)
    assert torch.equal(batched[:, starts["joint_vel"] : starts["joint_vel"] + layout.JOINTS], views["joint_vel"])
    assert torch.equal(batched[:, starts["obj_id"] : starts["obj_id"] + objects], onehot)
    assert torch.equal(batched[:, starts["prev_action"] : starts["prev_action"] + layout.JOINTS], prev_action)
    if include_targets:
        targets = batched[:, starts["targets"] :]
        offsets = layout.TARGET_OFFSETS
        torch.testing.assert_close(targets[:, offsets["centre_minus_tips"] + 3 : offsets["centre_minus_tips"] + 6],
                                   views["centre"] - views["fingertips"][:, 1])
        torch.testing.assert_close(targets[:, offsets["reference_minus_object"] : offsets["stage2"]],
                                   aim - views["obj_pos"])
        assert targets[:, offsets["stage2"]].tolist() == stage2.float().tolist()


def test_the_reward_inputs_of_a_state_read_are_one_definition():
    """reward.row_inputs on every row (torch) and compiled for one row give the same distances, angle, mean
    squared action and masks."""
    from bidexhd.sim import observation_layout as layout
    from bidexhd.sim.reward import row_inputs

    rows = 8
    q = random_vectors(rows, layout.QUANTITY_SIZE, 11) * 0.1
    start = layout.QUANTITY_OFFSETS["obj_quat"]
    q[:, start : start + 4] = unit_quaternions(rows, 12)
    reference, initial, track = (random_vectors(rows, 3, seed) * 0.1 for seed in (13, 14, 15))
    aim, action = unit_quaternions(rows, 16), random_vectors(rows, layout.JOINTS, 17)
    stage2 = torch.arange(rows) % 2 == 0
    for config in (RewardConfig(), RewardConfig(gate="or", quat_distance="cosine", align_to_track=True)):
        c = kernel_params(config)
        batched = row_inputs(c, q, slice(None), reference, initial, track, aim, stage2, action)
        arrays = [x.numpy() for x in (q, reference, initial, track, aim, stage2, action)]
        for row in range(rows):
            single = fused_step._row_inputs(c, arrays[0], row, *arrays[1:])
            for name, value in zip(RewardInputs._fields, single, strict=True):
                assert float(value) == pytest.approx(float(getattr(batched, name)[row]), rel=1e-5, abs=1e-6), name
