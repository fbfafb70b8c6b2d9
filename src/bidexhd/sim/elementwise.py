"""Primitives of the env-step functions that both the torch step and the fused CPU kernel run.

A piece of the step written as a plain function of arithmetic, comparisons, `//` and these primitives is defined
once: torch runs it on batched tensors with the bindings below, and `fused_step._scalar_version` compiles the same
code for one row with numba, the primitives rebound to scalar ones. Written so: the reward terms (`reward.TERMS`)
and their gates and masks (`reward.reward_inputs`), the stage machine and its clocks (`stages.stage_transition`,
`raw_tracking_index`, `tracking_index`, `reference_frame`), the metrics' per-threshold clocks
(`metrics.threshold_clock`, `commit_index`), the early terminations (sim/terminations.py), the vector maths of the
state read and the distances (sim/vector_math.py) and the observation row (`observations.write_observation`).

Conditionals on tensors are `where`, never `and` / `or` / `if`; an `if` on a configuration number (the same for
every row) is fine. A function that writes rows takes `row`: an int in the kernel, `slice(None)` (every row) in
torch, so `out[row, a:b] = x[row, c:d]` means the same in both.
"""

from __future__ import annotations

import torch


def maximum(x, y):
    """Elementwise max(x, y); y a number or a tensor broadcastable to x."""
    return x.clamp_min(y)


def minimum(x, y):
    """Elementwise min(x, y); y a number or a tensor broadcastable to x."""
    return x.clamp_max(y)


def exp(x):
    return torch.exp(x)


def cos(x):
    return torch.cos(x)


def sqrt(x):
    return torch.sqrt(x)


def atan2(y, x):
    return torch.atan2(y, x)


def absolute(x):
    return torch.abs(x)


def mean_square(x):
    """The mean of x² over the last axis: a row's values in the kernel, every row's in torch."""
    return x.square().mean(-1)


def where(condition, x, y):
    """x where condition holds, else y (tensors or numbers)."""
    return torch.where(condition, x, y)
