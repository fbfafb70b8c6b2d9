"""Typed configuration of one BC baseline run (paper §5.4): clone replayed demonstrations, no teachers."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Literal

from bidexhd.algorithms.student_config import STUDENT_NETS
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.retarget import RetargetConfig
from bidexhd.sim.student_observations import K_CHOICES


@dataclass(kw_only=True)
class BCConfig:
    category: str = "lift"
    """Task category (verb); BC clones every Train task of the category's groups (or of `groups`)."""
    groups: tuple[tuple[str, str, str], ...] = ()
    """Restrict to these sub-task groups of the category (empty: all of them)."""
    taskset: str = "tasks/grab_default.npz"
    """Task-set file (`bidexhd tasks build`)."""
    k_future: int = 5
    """Future object positions in the observation, as for the students (0 masks the input)."""
    num_points: int = 512
    """Points per object cloud (paper: 512)."""
    point_noise: float = 0.002
    """Std (m) of the Gaussian noise on every cloud point."""
    settle_steps: int = 25
    """Control steps the replay holds the first frame's joints before the demonstration plays (the hands start at
    the retargeted first frame, the objects at their demonstration pose, so this lets the contacts settle)."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """How the human hands are retargeted to joint trajectories (mink IK, `bidexhd.sim.retarget`)."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """EnvConfig fields to change, dotted for nested ones (as for teachers); the same env replays and evaluates."""
    num_envs: int = 32
    """Worlds of the rollouts that measure r1/r2 while training (env i → Train task i mod M)."""
    rollouts: int = 8
    """Control steps of the BC policy in those worlds per iteration (0: none; r1/r2 columns stay empty)."""
    nthread: int | None = None
    """MuJoCo rollout threads (None: all cores)."""
    iterations: int = 200
    """Passes (epochs) over the dataset."""
    batch_size: int = 256
    """Samples per side per gradient step."""
    loss: Literal["mse", "huber"] = "mse"
    """Regression loss on the mean action."""
    huber_delta: float = 0.01
    """δ of the Huber loss."""
    learning_rate: float = 3e-4
    """AdamW step size (as the students)."""
    weight_decay: float = 0.01
    """AdamW weight decay."""
    grad_norm_clip: float = 1.0
    """Global gradient-norm clip."""
    hidden_sizes: tuple[int, ...] = STUDENT_NETS["cpu"]
    """Head MLP widths after the PointNet embedding (the students' network)."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Head activation."""
    checkpoint_interval: int = 50
    """Write a checkpoint every this many iterations; 0: only at the end."""
    seed: int = 0
    """Seed of torch, numpy, Python, the env's reset noise and the point sampling."""
    device: str = "cpu"
    """Torch device of the policy."""
    torch_threads: int | None = 1
    """Torch CPU threads (None: torch's default)."""

    def __post_init__(self) -> None:
        if self.k_future not in K_CHOICES:
            raise ValueError(f"k_future {self.k_future} is not one of {', '.join(map(str, K_CHOICES))}")
        if isinstance(self.retarget, dict):
            self.retarget = RetargetConfig(**self.retarget)
        self.groups = tuple(tuple(g) for g in self.groups)
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)

    def env_recipe(self) -> TeacherConfig:
        """The env configuration as the teacher config that produces it (checkpoints carry it for evaluation)."""
        return TeacherConfig(taskset=self.taskset, seed=self.seed, env_overrides=dict(self.env_overrides))

    def env_config(self) -> EnvConfig:
        return self.env_recipe().env_config()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BCConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)
