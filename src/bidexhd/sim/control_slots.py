"""`ControlSlot`: the arrays one control step's joint targets are written into, with their torch views.

`BimanualEnv.step` writes its controls into two slots in turn, made once: fresh arrays and views each step cost
tens of µs at 16 envs, next to 2–4 ms of physics (BENCHMARKS.md, issue 14, session 21). The targets of the previous
step stay intact while the next ones are written from them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from bidexhd.sim.observation_layout import JOINTS


class ControlSlot(NamedTuple):
    action: np.ndarray  # (N, 44) float32, the clipped actions
    targets: np.ndarray  # (N, 44) float32, the joint targets
    ctrl: np.ndarray  # (N, nu) float64, MuJoCo's ctrl; columns no hand actuator drives stay 0
    stacked: np.ndarray  # (2N, 22) float32, the actions stacked by side (the next observations' previous action)
    action_tensor: Tensor  # views of the arrays above
    targets_tensor: Tensor
    stacked_tensor: Tensor


def control_slot(num_envs: int, nu: int) -> ControlSlot:
    action, targets = (np.zeros((num_envs, 2 * JOINTS), np.float32) for _ in range(2))
    stacked = np.zeros((2 * num_envs, JOINTS), np.float32)
    return ControlSlot(action, targets, np.zeros((num_envs, nu)), stacked, torch.from_numpy(action),
                       torch.from_numpy(targets), torch.from_numpy(stacked))
