"""The kinds of trained policy a checkpoint holds (its "policy" field) and how each is configured and evaluated.

One entry per kind: a new kind is a line here, not a branch in every reader. The config class and the evaluator
are named as "module:attribute" and imported when a checkpoint of that kind is read, so evaluating a teacher
never imports the students' code (and `evaluate` and `evaluate_student` need not import each other).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
from bidexhd.algorithms.evaluation_config import EVALUATION
from bidexhd.errors import CheckpointError


def _attribute(reference: str) -> Any:
    module, _, name = reference.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class PolicyKind:
    name: str
    """The checkpoint's "policy" value (absent in checkpoints older than the field: "teacher")."""
    config: str
    """The run's config class, "module:Class"."""
    evaluate: str
    """Its evaluator, "module:function" taking (path, payload, taskset=, episodes=, nthread=, seed=,
    show_progress=) and returning the evaluation JSON (`evaluate.py`'s schema)."""
    rollout: str
    """Its recorded-rollout policy, "module:function" taking (path, payload, seed, label) (`rollout_policy.py`)."""

    def config_class(self) -> type:
        return _attribute(self.config)

    def evaluator(self) -> Callable[..., dict[str, Any]]:
        return _attribute(self.evaluate)

    def rollout_policy(self) -> Callable[..., Any]:
        return _attribute(self.rollout)


_STUDENT_EVALUATION = "bidexhd.algorithms.evaluate_student:evaluate_student"
_STUDENT_ROLLOUT = "bidexhd.algorithms.rollout_policy:student_rollout_policy"
POLICY_KINDS = {kind.name: kind for kind in (
    PolicyKind("teacher", "bidexhd.algorithms.teacher_config:TeacherConfig",
               "bidexhd.algorithms.evaluate:evaluate_teacher",
               "bidexhd.algorithms.rollout_policy:teacher_rollout_policy"),
    PolicyKind("student", "bidexhd.algorithms.student_config:StudentConfig", _STUDENT_EVALUATION, _STUDENT_ROLLOUT),
    PolicyKind("bc", "bidexhd.algorithms.bc_config:BCConfig", _STUDENT_EVALUATION, _STUDENT_ROLLOUT),
)}


def policy_kind(payload: dict[str, Any], where: str | Path = "checkpoint") -> PolicyKind:
    """The kind of the checkpoint `payload`; an unknown one is a CheckpointError naming the field."""
    name = payload.get("policy", "teacher")
    if name not in POLICY_KINDS:
        raise CheckpointError(where, "policy", f"unknown policy kind '{name}' ({', '.join(POLICY_KINDS)})")
    return POLICY_KINDS[name]


def evaluate_checkpoint(checkpoint: str | Path, *, taskset: str | Path | None = None,
                        episodes: int = EVALUATION.episodes, nthread: int | None = EVALUATION.nthread,
                        seed: int = EVALUATION.seed, show_progress: bool = False) -> dict[str, Any]:
    """Evaluate a checkpoint (or a run directory's latest) of any kind on its task set's splits."""
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    path = resolve_checkpoint(checkpoint)
    payload = load_checkpoint(path)
    return policy_kind(payload, path).evaluator()(path, payload, taskset=taskset, episodes=episodes, nthread=nthread,
                                                  seed=seed, show_progress=show_progress)
