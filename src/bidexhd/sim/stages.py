"""Per-env BiDexHD stage machine: alignment (stage 1) until both objects stay near their reference, then tracking.

Stage 1 is complete once both objects have been within ε_succ of their reference positions (the r_bonus
condition of both sides) for `u` consecutive control steps. From the step of the switch, `reach_step`,
demo index i = ⌈(step − reach_step) / f⌉ is tracked, clipped to [0, l − 1]: index 0 at the switch step
itself, then f steps per index (paper §4.3, i = ⌈t_i / f⌉).

Call order per control step: `update` with this step's condition, then read `stage2`,
`tracking_index` and `finished` for the reward, the observation and termination.

Defaults: u = 10 control steps (0.2 s at 50 Hz), long enough that an object passing through the
ε-ball does not count as a hold. f comes from `tracking_frequency`: TACO at 30 fps and 50 Hz control give
f = 2 (25 fps, 1.2× slower than real time); GRAB at 50 fps gives f = 1. The paper gives neither value;
the public code uses u = f = 3 at 60 Hz (30 fps data replayed 1.5× slower), an earlier version u = 10.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

DEFAULT_U = 10
DEFAULT_F = 2


def tracking_frequency(control_hz: float, data_fps: float, slowdown: float = 1.0) -> int:
    """Control steps per demo step, f, so the demo plays back `slowdown` times real time or slower.

    ceil, not round: rounding down would replay faster than real time (50 Hz / 20 fps = 2.5 → 2 would
    give 25 fps). The public code's f = 3 at 60 Hz for 30 fps data is slowdown = 1.5.
    """
    ratio = slowdown * control_hz / data_fps
    return max(1, math.ceil(ratio - 1e-9))  # tolerance: 60 / 30 must stay 2 despite rounding error


class StageTracker:
    """Stage state of `num_envs` envs: `consecutive`, `stage2`, `reach_step` (−1 before the switch),
    `step` (updates since the env's last reset), all (N,) tensors on `device`.

    `f` may be an int or a (N,) tensor (envs replaying data of different rates). With `free_steps` set
    (the w/o stage-1 ablation) every env switches after that many steps, whatever the condition.
    """

    def __init__(self, num_envs: int, u: int = DEFAULT_U, f: int | Tensor = DEFAULT_F,
                 device: torch.device | str = "cpu", free_steps: int | None = None):
        if u < 1:
            raise ValueError(f"u must be >= 1, got {u}")
        self.u, self.free_steps, self.device = u, free_steps, torch.device(device)
        self.f = torch.as_tensor(f, dtype=torch.long, device=self.device).expand(num_envs).clone()
        if (self.f < 1).any():
            raise ValueError("f must be >= 1")
        zeros = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.consecutive = zeros.clone()
        self.step = zeros.clone()
        self.reach_step = zeros - 1
        self.stage2 = torch.zeros(num_envs, dtype=torch.bool, device=self.device)

    def update(self, both_within_eps: Tensor) -> None:
        """Advance one control step; `both_within_eps` (N,) bool: both objects within ε_succ of x̂_0 now."""
        self.step += 1
        self.consecutive = (self.consecutive + 1) * both_within_eps.to(torch.bool)
        reached = self.consecutive >= self.u if self.free_steps is None else self.step >= self.free_steps
        new = reached & ~self.stage2
        self.reach_step = torch.where(new, self.step, self.reach_step)
        self.stage2 |= new

    def _raw_index(self, ahead: int = 0) -> Tensor:
        offset = (self.step + ahead - self.reach_step).clamp_min(0)
        return torch.div(offset + self.f - 1, self.f, rounding_mode="floor")  # integer ceil

    def tracking_index(self, track_length: int | Tensor, ahead: int = 0) -> Tensor:
        """Demo index i (N,) long, clipped to [0, l − 1], `ahead` control steps from now (1: the index the next
        update gives an env already tracking); 0 for envs still in stage 1."""
        last = torch.as_tensor(track_length, device=self.device) - 1
        return torch.minimum(self._raw_index(ahead), last).clamp_min(0) * self.stage2

    def finished(self, track_length: int | Tensor) -> Tensor:
        """(N,) bool: the env is tracking and has reached the last demo index l − 1 (terminate it)."""
        last = torch.as_tensor(track_length, device=self.device) - 1
        return self.stage2 & (self._raw_index() >= last)

    def numpy_views(self) -> dict[str, np.ndarray]:
        """The state as numpy views sharing the tensors' storage (CPU only), for code that advances it in place (the
        fused CPU step); every method here assigns in place, so the views stay valid."""
        return {name: getattr(self, name).numpy() for name in ("consecutive", "step", "reach_step", "stage2")}

    def reset(self, env_ids: Tensor) -> None:
        """Restart the given envs (index tensor or (N,) bool mask) in stage 1 at step 0."""
        self.consecutive[env_ids] = 0
        self.step[env_ids] = 0
        self.reach_step[env_ids] = -1
        self.stage2[env_ids] = False
