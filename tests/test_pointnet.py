"""The student's PointNet and policy: output shapes, point-order invariance, the K = 0 mask."""

from __future__ import annotations

import torch

from bidexhd.algorithms.pointnet import EMBEDDING_SIZE, PointNet
from bidexhd.algorithms.student_policy import StudentPolicy, build_students, student_actions
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import student_observation_size


def test_pointnet_embeds_clouds_into_128_features_whatever_the_point_order():
    torch.manual_seed(0)
    net = PointNet()
    clouds = torch.randn(3, 64, 3)
    out = net(clouds)
    assert out.shape == (3, EMBEDDING_SIZE)
    shuffled = clouds[:, torch.randperm(64)]
    assert torch.allclose(net(shuffled), out, atol=1e-6)
    # ...but it does see the shape: moving one point changes the embedding
    moved = clouds.clone()
    moved[:, 0] += 0.5
    assert not torch.allclose(net(moved), out, atol=1e-4)


def test_policy_maps_flat_observations_to_actions_per_side():
    torch.manual_seed(0)
    k, points = 5, 16
    size = student_observation_size(k, points)
    assert size == PROPRIO_SIZE + 15 + 48
    students = build_students(PROPRIO_SIZE + 3 * k, points, hidden_sizes=(32, 32))
    obs = torch.randn(2 * 4, size)
    actions = student_actions(students, obs)
    assert actions["left"].shape == actions["right"].shape == (4, 22)
    # each side reads its own rows: changing the right rows leaves the left actions alone
    obs[4:] += 1.0
    assert torch.equal(student_actions(students, obs)["left"], actions["left"])
    assert not torch.allclose(student_actions(students, obs)["right"], actions["right"])


def test_policy_without_log_std_is_deterministic_and_says_so():
    policy = StudentPolicy(PROPRIO_SIZE, 8, hidden_sizes=(16,))
    obs = torch.randn(2, student_observation_size(0, 8))
    assert torch.equal(policy(obs), policy(obs))
    try:
        policy.distribution(obs)
    except ValueError as error:
        assert "log-std" in str(error)
    else:
        raise AssertionError("distribution() must refuse without a log-std")
    stochastic = StudentPolicy(PROPRIO_SIZE, 8, hidden_sizes=(16,), init_std=0.5)
    assert torch.allclose(stochastic.distribution(obs).stddev, torch.full((2, 22), 0.5))


def test_cpu_point_features_match_the_layers_as_written_values_and_gradients():
    torch.manual_seed(0)
    net = PointNet().double()
    clouds = torch.randn(4, 40, 3, dtype=torch.float64)
    clouds[:, 1] = clouds[:, 0]  # equal points: ties in the max
    weights = torch.randn(4, EMBEDDING_SIZE, dtype=torch.float64)
    fast, written = net(clouds), net.head(net.pooled_features(clouds))
    assert torch.allclose(fast, written, atol=1e-12)
    grads = torch.autograd.grad((fast * weights).sum(), list(net.parameters()))
    expected = torch.autograd.grad((written * weights).sum(), list(net.parameters()))
    for (name, _), got, want in zip(net.named_parameters(), grads, expected, strict=True):
        assert torch.allclose(got, want, atol=1e-12), name
    with torch.no_grad():  # the acting path keeps nothing for a backward pass and computes the same
        assert torch.allclose(net(clouds), fast, atol=1e-12)
