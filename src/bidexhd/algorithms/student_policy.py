"""The student policy of one side: PointNet over the object's cloud, an MLP over [proprioception, future, cloud
embedding], the mean action out (deterministic, as DAgger's students act in the public code).

The vector part of the observation is standardised by a running mean and std (updated while training), since
joint velocities, positions and quaternions differ in scale by orders of magnitude; the cloud is not (PointNet
centres it itself). With `init_std` set the policy also holds a state-independent log-std, for stochastic acting.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from bidexhd.algorithms.models import ACTIVATIONS, mlp
from bidexhd.algorithms.pointnet import PointNet
from bidexhd.sim.student_observations import split_student_observation


class RunningNorm(nn.Module):
    """Running mean/variance (Chan et al.'s parallel update), kept in buffers so they live in the state_dict."""

    def __init__(self, size: int, epsilon: float = 1e-5, clip: float = 5.0):
        super().__init__()
        self.epsilon, self.clip = epsilon, clip
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.zeros(()))

    def update(self, x: Tensor) -> None:
        batch_mean, batch_var, n = x.mean(dim=0), x.var(dim=0, unbiased=False), x.shape[0]
        total = self.count + n
        delta = batch_mean - self.mean
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.mean.add_(delta * n / total)
        self.count.copy_(total)

    def forward(self, x: Tensor) -> Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + self.epsilon)).clamp(-self.clip, self.clip)


class StudentPolicy(nn.Module):
    def __init__(self, vector_size: int, num_points: int, action_size: int = 22,
                 hidden_sizes: Sequence[int] = (512, 512, 256), activation: str = "elu",
                 init_std: float | None = None):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation '{activation}' is not one of {', '.join(ACTIVATIONS)}")
        self.num_points = num_points
        self.norm = RunningNorm(vector_size)
        self.pointnet = PointNet()
        self.net = mlp(vector_size + self.pointnet.output_size, hidden_sizes, activation)
        self.mean = nn.Linear(hidden_sizes[-1], action_size)
        nn.init.orthogonal_(self.mean.weight, 0.01)  # start near zero actions, like the teachers
        nn.init.zeros_(self.mean.bias)
        self.log_std = nn.Parameter(torch.full((action_size,), math.log(init_std))) if init_std else None

    def forward(self, obs: Tensor) -> Tensor:
        """(batch, size) student observations -> (batch, action_size) mean actions."""
        vector, points = split_student_observation(obs, self.num_points)
        return self.mean(self.net(torch.cat([self.norm(vector), self.pointnet(points)], dim=1)))

    def distribution(self, obs: Tensor) -> torch.distributions.Normal:
        if self.log_std is None:
            raise ValueError("this student has no log-std (built without init_std): it acts deterministically")
        return torch.distributions.Normal(self(obs), self.log_std.exp())


def build_students(vector_size: int, num_points: int, hidden_sizes: Sequence[int], activation: str = "elu",
                   action_size: int = 22) -> nn.ModuleDict:
    """One student per side (the paper's π_φ^left and π_φ^right), each with its own PointNet."""
    return nn.ModuleDict({side: StudentPolicy(vector_size, num_points, action_size, hidden_sizes, activation)
                          for side in ("left", "right")})


def student_actions(students: nn.ModuleDict, obs: Tensor) -> dict[str, Tensor]:
    """Stacked student observations (2N, size) -> each side's mean actions {side: (N, 22)}."""
    left, right = obs.chunk(2, dim=0)
    return {"left": students["left"](left), "right": students["right"](right)}
