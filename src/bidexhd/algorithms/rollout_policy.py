"""What a recorded rollout runs: a checkpoint (teacher, student or BC) or a baseline, as evaluation runs it.

Each is the env configuration evaluation uses (no training aids, the given reset seed) and a factory that turns
the built env into a policy (teacher observations → actions per side), so `rollout.py` needs no policy-specific
code.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bidexhd.algorithms.evaluate import Policy
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides, without_training_aids


@dataclass(frozen=True)
class RolloutPolicy:
    name: str
    """Shown in captions and the viewer: "hold", "replay", "teacher ippo (RUN)", "student dagger (RUN)"."""
    kind: str
    """"baseline", "teacher", "student" or "bc"."""
    env_config: EnvConfig
    """The configuration its envs run (evaluation's: true initial state and physics)."""
    taskset: str | None
    """The task set the checkpoint trained on (None for a baseline: the caller names one)."""
    make: Callable[[BimanualEnv], Policy]
    """Builds the policy for an env of `env_config`."""


def baseline_policy(baseline: str, seed: int = 0, overrides: Mapping[str, Any] | None = None) -> RolloutPolicy:
    """`overrides`: EnvConfig fields to set, dotted for nested ones (e.g. {"reference.grasp_approach": "preshape"}),
    as `bidexhd evaluate --baseline --env` sets them."""
    from bidexhd.algorithms.evaluate_baseline import baseline_env_config, zero_actions

    config = apply_overrides(baseline_env_config(baseline, seed), overrides or {})

    def make(env: BimanualEnv) -> Policy:
        zeros = zero_actions(env)
        return lambda _: zeros

    return RolloutPolicy(baseline, "baseline", config, None, make)


def checkpoint_policy(checkpoint: str | Path, seed: int = 0) -> RolloutPolicy:
    from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
    from bidexhd.algorithms.policy_kinds import policy_kind

    path = resolve_checkpoint(checkpoint)
    payload = load_checkpoint(path)
    return policy_kind(payload, path).rollout_policy()(path, payload, seed, Path(checkpoint).name)


def teacher_rollout_policy(path: Path, payload: dict[str, Any], seed: int, label: str) -> RolloutPolicy:
    """A teacher's rollout; `label` (the checkpoint as the user named it) goes into its title."""
    from bidexhd.algorithms.teacher_config import TeacherConfig
    from bidexhd.algorithms.teacher_pool import TeacherPool, TeacherRun

    config = TeacherConfig.from_dict(payload["config"], str(path))
    run = TeacherRun.from_checkpoint(str(path), path, payload)
    return RolloutPolicy(f"teacher {config.algo} ({label})", "teacher",
                         without_training_aids(config.env_config(), seed=seed), config.taskset,
                         lambda env: TeacherPool([run], env).label)


def student_rollout_policy(path: Path, payload: dict[str, Any], seed: int, label: str) -> RolloutPolicy:
    """A student's or BC policy's rollout (both are point-cloud students); `label` as for teachers."""
    from bidexhd.algorithms.evaluate_student import load_students
    from bidexhd.algorithms.student_policy import student_actions
    from bidexhd.algorithms.teacher_config import TeacherConfig
    from bidexhd.sim.student_observations import StudentObservations

    kind = payload["policy"]
    config, students = load_students(payload)
    recipe = TeacherConfig.from_dict(payload["teacher_config"], str(path))

    def make(env: BimanualEnv) -> Policy:
        observer = StudentObservations(env, config.k_future, config.num_points, config.point_noise, seed)
        return lambda _: student_actions(students, observer.observe())

    algo = "dagger" if kind == "student" else "bc"
    return RolloutPolicy(f"{kind} {algo} ({label})", kind, without_training_aids(recipe.env_config(), seed=seed),
                         str(config.taskset or recipe.taskset), make)
