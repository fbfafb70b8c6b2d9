"""How a policy is evaluated: the defaults of `bidexhd evaluate`'s flags and of every evaluation function."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class EvaluationConfig:
    episodes: int = 4
    """Episodes per task (envs per task): every env runs one full episode of the policy's mean actions."""
    nthread: int | None = None
    """MuJoCo threads (none: every core)."""
    seed: int = 0
    """Seed of the initial object noise."""


EVALUATION = EvaluationConfig()
"""The defaults, for the evaluation functions' keywords."""
