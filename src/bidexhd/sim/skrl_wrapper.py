"""The adapter skrl's multi-agent trainers need around `BimanualEnv` (spaces, dict-of-tensor step)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from skrl.envs.wrappers.torch.base import MultiAgentEnvWrapper

from bidexhd.sim.env import BimanualEnv


class SkrlBimanualEnv(MultiAgentEnvWrapper):
    """skrl view of a BimanualEnv: agents `left` and `right`, Box spaces, a shared state for MAPPO."""

    def __init__(self, env: BimanualEnv):
        super().__init__(env)
        self.env = env
        observation = gymnasium.spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
        action = gymnasium.spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
        self._observation_spaces = {agent: observation for agent in env.possible_agents}
        self._action_spaces = {agent: action for agent in env.possible_agents}
        self._state_space = gymnasium.spaces.Box(-np.inf, np.inf, (2 * env.observation_size,), np.float32)

    @property
    def agents(self) -> list[str]:
        return list(self.env.possible_agents)

    @property
    def possible_agents(self) -> list[str]:
        return list(self.env.possible_agents)

    @property
    def num_envs(self) -> int:
        return self.env.num_envs

    @property
    def observation_spaces(self) -> dict[str, gymnasium.Space]:
        return self._observation_spaces

    @property
    def action_spaces(self) -> dict[str, gymnasium.Space]:
        return self._action_spaces

    @property
    def state_spaces(self) -> dict[str, gymnasium.Space]:
        return {agent: self._state_space for agent in self.possible_agents}

    def reset(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        return self.env.reset()

    def step(self, actions: dict[str, torch.Tensor]):
        return self.env.step(actions)

    def state(self) -> dict[str, torch.Tensor]:
        """skrl's multi-agent algorithms index the state by agent: every agent sees the same global state."""
        state = self.env.state()
        return {agent: state for agent in self.possible_agents}

    def render(self, *args, **kwargs) -> None:
        return None

    def close(self) -> None:
        self.env.close()
