"""Typed configuration of one BC baseline run (paper §5.4): clone replayed demonstrations, no teachers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from bidexhd.algorithms.student_config import ImitationConfig
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env_config import ENV_DEFAULTS, EnvConfig
from bidexhd.sim.retarget import RetargetConfig
from bidexhd.tasks.taskset import DEFAULT_TASKSET
from bidexhd.utils.config_checks import check_count, check_counts


@dataclass(kw_only=True)
class BCConfig(ImitationConfig):
    groups: tuple[tuple[str, str, str], ...] = ()
    """Restrict to these sub-task groups of the category (empty: all of them)."""
    taskset: str = DEFAULT_TASKSET
    """Task-set file (`bidexhd tasks build`)."""
    settle_steps: int = 25
    """Control steps the replay holds the first frame's joints before the demonstration plays (the hands start at
    the retargeted first frame, the objects at their demonstration pose, so this lets the contacts settle)."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """How the human hands are retargeted to joint trajectories (mink IK, `bidexhd.sim.retarget`)."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """EnvConfig fields to change, dotted for nested ones (as for teachers); the same env replays and evaluates."""
    env_defaults: int = ENV_DEFAULTS
    """The generation of EnvConfig defaults the overrides apply to (as for teachers: TeacherConfig.env_defaults)."""
    num_envs: int = 32
    """Worlds of the rollouts that measure r1/r2 while training (env i → Train task i mod M)."""
    rollouts: int = 8
    """Control steps of the BC policy in those worlds per iteration (0: none; r1/r2 columns stay empty)."""
    iterations: int = 200
    """Passes (epochs) over the dataset."""
    batch_size: int = 256
    """Samples per side per gradient step."""
    checkpoint_interval: int = 50
    """Write a checkpoint every this many iterations; 0: only at the end."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.retarget, dict):
            self.retarget = RetargetConfig(**self.retarget)
        self.groups = tuple(tuple(g) for g in self.groups)
        check_counts(self, ("settle_steps", "rollouts"), minimum=0)
        check_count(self, "batch_size")
        self.env_config()  # a bad --env override fails here

    def env_recipe(self) -> TeacherConfig:
        """The env configuration as the teacher config that produces it (checkpoints carry it for evaluation)."""
        return TeacherConfig(taskset=self.taskset, seed=self.seed, env_overrides=dict(self.env_overrides),
                             env_defaults=self.env_defaults)

    def env_config(self) -> EnvConfig:
        return self.env_recipe().env_config()

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str | None = None) -> BCConfig:
        return super().from_dict({"env_defaults": 1, **data}, where)  # saved before env_defaults: generation 1
