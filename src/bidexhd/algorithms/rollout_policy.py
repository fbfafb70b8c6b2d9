"""What a recorded rollout runs: a checkpoint (teacher, student or BC) or a baseline, as evaluation runs it.

Each is the env configuration evaluation uses (no training aids, the given reset seed) and a factory that turns
the built env into a policy (teacher observations → actions per side), so `rollout.py` needs no policy-specific
code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bidexhd.algorithms.evaluate import Policy
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, without_training_aids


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


def baseline_policy(baseline: str, seed: int = 0) -> RolloutPolicy:
    from bidexhd.algorithms.evaluate_baseline import baseline_env_config, zero_actions

    config = baseline_env_config(baseline, seed)

    def make(env: BimanualEnv) -> Policy:
        zeros = zero_actions(env)
        return lambda _: zeros

    return RolloutPolicy(baseline, "baseline", config, None, make)


def checkpoint_policy(checkpoint: str | Path, seed: int = 0) -> RolloutPolicy:
    from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
    from bidexhd.algorithms.teacher_config import TeacherConfig

    path = resolve_checkpoint(checkpoint)
    payload = load_checkpoint(path)
    kind = payload.get("policy", "teacher")
    if kind == "teacher":
        from bidexhd.algorithms.teacher_pool import TeacherPool, TeacherRun

        config = TeacherConfig.from_dict(payload["config"])
        run = TeacherRun(str(path), path, config, payload["modules"])
        return RolloutPolicy(f"teacher {config.algo} ({Path(checkpoint).name})", kind,
                             without_training_aids(config.env_config(), seed=seed), config.taskset,
                             lambda env: TeacherPool([run], env).label)
    from bidexhd.algorithms.evaluate_student import load_students
    from bidexhd.algorithms.student_policy import student_actions
    from bidexhd.sim.student_observations import StudentObservations

    config, students = load_students(payload)
    recipe = TeacherConfig.from_dict(payload["teacher_config"])

    def make(env: BimanualEnv) -> Policy:
        observer = StudentObservations(env, config.k_future, config.num_points, config.point_noise, seed)
        return lambda _: student_actions(students, observer.observe())

    algo = "dagger" if kind == "student" else "bc"
    return RolloutPolicy(f"{kind} {algo} ({Path(checkpoint).name})", kind,
                         without_training_aids(recipe.env_config(), seed=seed),
                         str(config.taskset or recipe.taskset), make)
