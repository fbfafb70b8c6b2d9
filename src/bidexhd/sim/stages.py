"""Per-env BiDexHD stage machine: alignment (stage 1) until both objects stay near their reference, then tracking.

Stage 1 is complete once both objects have been within ε_succ of their reference positions (the r_bonus
condition of both sides) for `u` consecutive control steps. From the step of the switch, `reach_step`,
demo index i = ⌈(step − reach_step) / f⌉ is tracked, clipped to [0, l − 1]: index 0 at the switch step
itself, then f steps per index (paper §4.3, i = ⌈t_i / f⌉).

Call order per control step: `update` with this step's condition, then read `stage2`,
`tracking_index` and `finished` for the reward, the observation and termination.

The transition and the clocks are the elementwise functions below (`stage_transition`, `raw_tracking_index`,
`tracking_index`, `reference_frame`): StageTracker runs them on (N,) tensors and the fused CPU kernel compiles the
same code for one env (sim/elementwise.py), so the machine is written once.

Defaults: u = 10 control steps (0.2 s at 50 Hz), long enough that an object passing through the
ε-ball does not count as a hold. f comes from `tracking_frequency` with EnvConfig.tracking_slowdown = 1.5, the
public code's: GRAB at 50 fps and 50 Hz control gives f = 2 (25 fps, 2× slower than real time), TACO at 30 fps
f = 3 (16.7 fps). The paper gives neither value; the public code uses u = f = 3 at 60 Hz (30 fps data replayed
1.5× slower), an earlier version u = 10.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

# the elementwise functions use only these primitives, which fused_step rebinds to scalar ones
from bidexhd.sim.elementwise import maximum, minimum, where

DEFAULT_U = 10
DEFAULT_F = 2


def tracking_frequency(control_hz: float, data_fps: float, slowdown: float = 1.0) -> int:
    """Control steps per demo step, f, so the demo plays back `slowdown` times real time or slower.

    ceil, not round: rounding down would replay faster than real time (50 Hz / 20 fps = 2.5 → 2 would
    give 25 fps). The public code's f = 3 at 60 Hz for 30 fps data is slowdown = 1.5.
    """
    ratio = slowdown * control_hz / data_fps
    return max(1, math.ceil(ratio - 1e-9))  # tolerance: 60 / 30 must stay 2 despite rounding error


def stage_transition(consecutive, step, reach_step, stage2, within, u, free_steps):
    """One control step of the stage machine: (consecutive, step, reach_step, stage2) after it. `within`: both
    objects are within ε_succ of x̂_0 now; `free_steps` < 0 switches after a u-step hold, else after that many
    steps (the w/o stage-1 ablation)."""
    step = step + 1
    consecutive = where(within, consecutive + 1, 0)
    reached = consecutive >= u if free_steps < 0 else step >= free_steps
    reach_step = where(stage2, reach_step, where(reached, step, reach_step))
    return consecutive, step, reach_step, where(stage2, stage2, reached)


def raw_tracking_index(step, reach_step, frequency, ahead):
    """⌈(step + ahead − reach_step) / f⌉, at least 0, before clipping to the tracked segment."""
    return (maximum(step + ahead - reach_step, 0) + frequency - 1) // frequency


def tracking_index(step, reach_step, stage2, frequency, length, ahead):
    """Demo index i, clipped to [0, l − 1], `ahead` control steps from now; 0 in stage 1."""
    index = maximum(minimum(raw_tracking_index(step, reach_step, frequency, ahead), length - 1), 0)
    return where(stage2, index, 0)


def reference_frame(step, reach_step, stage2, ahead, stage1_length, track_length):
    """The residual reference's row `ahead` control steps from now: the stage-1 row (approach, grasp, carry, then
    the last carry row held) or, in stage 2, the tracked row one per control step since the switch."""
    tracked = minimum(maximum(step + ahead - reach_step, 0), track_length - 1)
    return where(stage2, tracked, minimum(step + ahead, stage1_length - 1))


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
        free_steps = -1 if self.free_steps is None else self.free_steps
        state = stage_transition(self.consecutive, self.step, self.reach_step, self.stage2,
                                 both_within_eps.to(torch.bool), self.u, free_steps)
        for name, value in zip(("consecutive", "step", "reach_step", "stage2"), state, strict=True):
            getattr(self, name).copy_(value)  # in place: the fused kernel views these tensors

    def tracking_index(self, track_length: int | Tensor, ahead: int = 0) -> Tensor:
        """Demo index i (N,) long, clipped to [0, l − 1], `ahead` control steps from now (1: the index the next
        update gives an env already tracking); 0 for envs still in stage 1."""
        length = torch.as_tensor(track_length, device=self.device)
        return tracking_index(self.step, self.reach_step, self.stage2, self.f, length, ahead)

    def finished(self, track_length: int | Tensor) -> Tensor:
        """(N,) bool: the env is tracking and has reached the last demo index l − 1 (terminate it)."""
        last = torch.as_tensor(track_length, device=self.device) - 1
        return self.stage2 & (raw_tracking_index(self.step, self.reach_step, self.f, 0) >= last)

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
