"""What the skrl agents see of a `BimanualEnv`: per-hand dicts (IPPO/MAPPO) or one concatenated view (PPO).

Both adapters zero non-finite numbers: the step on which a world blows up reads its diverged state before
the env resets it, and a single NaN reward would poison every advantage through the batch normalisation.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import torch
from torch import Tensor

from bidexhd.sim.env import BimanualEnv


def finite(x: Tensor) -> Tensor:
    return torch.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)


def _box(size: int, bound: float = np.inf) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(-bound, bound, (size,), np.float32)


class MultiAgentEnv:
    """Agents `left` and `right`, each with its own observation and reward. `state()` is a dict as skrl's
    multi-agent algorithms expect it: the shared state (both observations) for MAPPO, None for IPPO."""

    def __init__(self, env: BimanualEnv, shared_state: bool):
        self.env, self.shared_state = env, shared_state
        self.num_envs, self.possible_agents = env.num_envs, list(env.possible_agents)
        self.observation_spaces = {a: _box(env.observation_size) for a in self.possible_agents}
        self.action_spaces = {a: _box(env.action_size, 1.0) for a in self.possible_agents}
        state = _box(env.critic_size) if shared_state else None
        self.state_spaces = {a: state for a in self.possible_agents}

    def reset(self, seed: int | None = None) -> tuple[dict[str, Tensor], dict]:
        obs, info = self.env.reset(seed=seed)
        return {a: finite(o) for a, o in obs.items()}, info

    def step(self, actions: dict[str, Tensor]):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        return ({a: finite(o) for a, o in obs.items()}, {a: finite(r) for a, r in rewards.items()},
                terminated, truncated, info)

    def state(self) -> dict[str, Tensor | None]:
        state = finite(self.env.state()) if self.shared_state else None
        return {a: state for a in self.possible_agents}

    def mean_actions(self, outputs: dict) -> dict[str, Tensor]:
        return {a: outputs[a]["mean_actions"] for a in self.possible_agents}


class CentralisedEnv:
    """One agent over both hands (the paper's BiDexHD-PPO): o_left ⊕ o_right in, 44 actions out (left
    then right), reward r_left + r_right. An episode ends for both hands at once, so either side's flags do."""

    possible_agents = ("both",)

    def __init__(self, env: BimanualEnv):
        self.env, self.num_envs = env, env.num_envs
        self.observation_space = _box(env.critic_size)
        self.action_space = _box(2 * env.action_size, 1.0)
        self.state_space = None

    def _join(self, obs: dict[str, Tensor]) -> Tensor:
        return finite(torch.cat([obs["left"], obs["right"]], dim=1))

    def reset(self, seed: int | None = None) -> tuple[Tensor, dict]:
        obs, info = self.env.reset(seed=seed)
        return self._join(obs), info

    def step(self, actions: Tensor):
        left, right = actions.split(self.env.action_size, dim=1)
        obs, rewards, terminated, truncated, info = self.env.step({"left": left, "right": right})
        reward = finite(rewards["left"]) + finite(rewards["right"])
        return self._join(obs), reward, terminated["left"], truncated["left"], info

    def state(self) -> None:
        return None

    def mean_actions(self, outputs: dict) -> Tensor:
        return outputs["mean_actions"]
