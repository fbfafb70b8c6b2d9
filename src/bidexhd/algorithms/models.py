"""Actor and critic MLPs as skrl models: a Gaussian policy with a state-independent log-std and a value head.

Initialisation follows the public code (orthogonal; gain √2 on hidden layers, 0.01 on the action mean so
the first actions are near zero, 1.0 on the value output).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gymnasium
import torch
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from torch import nn

ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def mlp(inputs: int, hidden_sizes: Sequence[int], activation: str = "elu") -> nn.Sequential:
    layers: list[nn.Module] = []
    for size in hidden_sizes:
        linear = nn.Linear(inputs, size)
        _orthogonal(linear, math.sqrt(2.0))
        layers += [linear, ACTIVATIONS[activation]()]
        inputs = size
    return nn.Sequential(*layers)


def _orthogonal(linear: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(linear.weight, gain)
    nn.init.zeros_(linear.bias)
    return linear


class Policy(GaussianMixin, Model):
    """π(a | o): MLP mean, one learned log-std per action dimension. Actions are not clipped here (the env
    clamps them to [-1, 1]) so that log-probabilities stay those of the sampled actions."""

    def __init__(self, observation_space: gymnasium.Space, action_space: gymnasium.Space,
                 hidden_sizes: Sequence[int], activation: str = "elu", init_std: float = 0.64,
                 device: str | torch.device | None = None):
        Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
        GaussianMixin.__init__(self, clip_actions=False, clip_log_std=True, min_log_std=-20.0, max_log_std=2.0)
        self.net = mlp(self.num_observations, hidden_sizes, activation)
        self.mean = _orthogonal(nn.Linear(hidden_sizes[-1], self.num_actions), 0.01)
        self.log_std = nn.Parameter(torch.full((self.num_actions,), math.log(init_std)))

    def compute(self, inputs: dict, role: str = "") -> tuple[torch.Tensor, dict]:
        return self.mean(self.net(inputs["observations"])), {"log_std": self.log_std}


class Value(DeterministicMixin, Model):
    """V(o) for IPPO and PPO, or V(s) on the shared state for MAPPO (`input_key="states"`)."""

    def __init__(self, input_space: gymnasium.Space, hidden_sizes: Sequence[int], activation: str = "elu",
                 input_key: str = "observations", device: str | torch.device | None = None):
        space = {"observation_space": input_space} if input_key == "observations" else {"state_space": input_space}
        Model.__init__(self, action_space=gymnasium.spaces.Box(-math.inf, math.inf, (1,)), device=device, **space)
        DeterministicMixin.__init__(self, clip_actions=False)
        self.input_key = input_key
        inputs = self.num_observations if input_key == "observations" else self.num_states
        self.net = mlp(inputs, hidden_sizes, activation)
        self.value = _orthogonal(nn.Linear(hidden_sizes[-1], 1), 1.0)

    def compute(self, inputs: dict, role: str = "") -> tuple[torch.Tensor, dict]:
        return self.value(self.net(inputs[self.input_key])), {}
