"""95 % percentile bootstrap over episodes within tasks (numpy only).

Every report cell is a fixed weighted sum of per-task episode means (the weights are how the cell averages tasks,
then sub-tasks, then seeds). One resample draws each task's episodes with replacement, recomputes its mean and
the weighted sum; `RESAMPLES` of them give the interval. A task's resamples come from its own generator, seeded by
`SEED` and the task's identity (evaluation file, split, task id), so an interval does not depend on which other
cells a report computes, and r1 and r2 of a task are resampled with the same episodes.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

RESAMPLES = 2000
SEED = 2000
LEVEL = 0.95


@lru_cache(maxsize=1 << 15)
def resampled_means(identity: str, values: tuple[float, ...], resamples: int = RESAMPLES) -> np.ndarray:
    """(resamples,) means of `values` drawn with replacement; the same draws for the same identity and length."""
    rng = np.random.default_rng([SEED, zlib.crc32(identity.encode())])
    episodes = np.asarray(values, dtype=np.float64)
    picks = rng.integers(0, len(episodes), size=(resamples, len(episodes)))
    return episodes[picks].mean(axis=1)


def interval(parts: Sequence[tuple[float, str, tuple[float, ...]]], resamples: int = RESAMPLES,
             level: float = LEVEL) -> tuple[float, float]:
    """(low, high) of sum(weight · task mean) over `parts` = (weight, task identity, per-episode values)."""
    if not parts:
        raise ValueError("no tasks to bootstrap over")
    total = np.zeros(resamples)
    for weight, identity, values in parts:
        total += weight * resampled_means(identity, tuple(values), resamples)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(total, [tail, 100 - tail])
    return float(low), float(high)
