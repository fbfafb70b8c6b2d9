"""Typed configurations of the point-cloud policies: `StudentConfig` (DAgger distillation of a category's teachers,
paper §4.4 and appendix C) on top of `ImitationConfig`, which it shares with the BC baseline (`bc_config.py`)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any, Literal

from bidexhd.sim.student_observations import K_CHOICES
from bidexhd.utils.config_checks import check_counts, check_number, check_sizes, config_from_mapping

STUDENT_NETS = {"paper": (1024, 1024, 512, 512, 512, 256, 256), "cpu": (512, 512, 256), "tiny": (32, 32)}


@dataclass(kw_only=True)
class ImitationConfig:
    """What students and the BC baseline share: the category, the observation, the network and the regression."""

    category: str = "lift"
    """Task category (the verb) whose Train tasks the policy learns."""
    k_future: int = 5
    """Future object positions in the observation (paper: K ∈ {0, 1, 2, 5}, 5 by default; 0 masks the input)."""
    num_points: int = 512
    """Points P per object cloud, drawn each step from the 4096 pre-sampled surface points (paper: 512)."""
    point_noise: float = 0.002
    """Std (m) of the Gaussian noise on every cloud point (the paper adds noise without giving its size)."""
    num_envs: int = 64
    """Parallel worlds; env i runs task i mod M of the Train tasks."""
    nthread: int | None = None
    """MuJoCo rollout threads (None: all cores)."""
    iterations: int = 500
    """Training iterations."""
    loss: Literal["mse", "huber"] = "mse"
    """Regression loss on the mean action: mse (paper) or huber (public code)."""
    huber_delta: float = 0.01
    """δ of the Huber loss (public code: 0.01)."""
    learning_rate: float = 3e-4
    """AdamW step size (paper)."""
    weight_decay: float = 0.01
    """AdamW weight decay (torch's default)."""
    grad_norm_clip: float = 1.0
    """Global gradient-norm clip (public code: 1)."""
    hidden_sizes: tuple[int, ...] = STUDENT_NETS["cpu"]
    """Head MLP widths after the 128-d PointNet embedding: a preset (paper, the public code's: 1024, 1024, 512, 512,
    512, 256, 256; cpu: 512, 512, 256; tiny: 32, 32) or widths like 256,128."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Head activation (public code: ELU)."""
    checkpoint_interval: int = 100
    """Write a checkpoint every this many iterations; 0: only at the end."""
    cpu_budget_minutes: float | None = None
    """Stop (with a checkpoint) once the run's process CPU time, summed over resumes, reaches this; None: no
    limit (as for teachers)."""
    seed: int = 0
    """Seed of torch, numpy, Python, the env's reset noise and the point sampling."""
    device: str = "cpu"
    """Torch device of the policies (and teachers)."""
    torch_threads: int | None = 1
    """Torch CPU threads (None: torch's default); 1 leaves the cores to MuJoCo (see TeacherConfig)."""

    def __post_init__(self) -> None:
        if self.k_future not in K_CHOICES:
            raise ValueError(f"k_future {self.k_future} is not one of {', '.join(map(str, K_CHOICES))}")
        if self.loss not in ("mse", "huber"):
            raise ValueError(f"loss '{self.loss}' is not mse or huber")
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        check_counts(self, ("num_points", "num_envs", "iterations"))
        check_counts(self, ("nthread", "torch_threads"), optional=True)
        check_counts(self, ("checkpoint_interval", "seed"), minimum=0)
        check_sizes(self, "hidden_sizes")
        for name in ("point_noise", "weight_decay", "grad_norm_clip"):
            check_number(self, name, minimum=0)
        for name in ("huber_delta", "learning_rate"):
            check_number(self, name, above=0)
        check_number(self, "cpu_budget_minutes", above=0, optional=True)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str | None = None):
        return config_from_mapping(cls, data, where)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


@dataclass(kw_only=True)
class StudentConfig(ImitationConfig):
    teachers: tuple[str, ...] = ()
    """Teacher run directories (`bidexhd train teacher`), one per sub-task group of the category; each env is
    labelled by the teacher of its task's group; groups without a teacher are left out. All must share one env
    configuration."""
    taskset: str | None = None
    """Task-set file; None: the one the first teacher trained on."""
    rollouts: int = 8
    """Control steps per env per iteration (paper: 8)."""
    learning_epochs: int = 5
    """Passes over each iteration's data (paper: 5)."""
    mini_batches: int = 4
    """Mini-batches per epoch."""
    expert_probability: float = 0.05
    """Probability p that an env executes its teacher's action instead of the student's at a step (paper: 0.05);
    drawn per env and step. Every step is labelled by the teacher either way."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_counts(self, ("rollouts", "learning_epochs", "mini_batches"))
        check_number(self, "expert_probability", minimum=0, maximum=1)
        self.teachers = tuple(str(t) for t in self.teachers)
