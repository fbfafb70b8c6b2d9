"""Sizes of a reproduction: which groups and Table 1 rows to run, and how long each run trains.

`paper` is the paper's protocol (appendix B.5: 15000 teacher envs, 5000 student envs, 512 points per
cloud, the paper networks, on CUDA with the MuJoCo Warp physics backend; the paper gives wall-clock, not
iterations: ~2 days per teacher, ~1 day per student on one A100, and the public code's teacher checkpoints
sit at 3.5k–24k iterations). `cpu` (the defaults below) scales it to one 2-core machine from BENCHMARKS.md:
the `cpu` teacher net at 64 envs runs ~500–1200 env steps/s overall, i.e. 0.5–1.2 s per iteration of
64 × 8 steps, so 1500 iterations take 13–30 min and the 35 teacher runs (7 groups × 5 rows) 7–17 h. A
student iteration of 32 envs × 512 points took 33 s there, of 16 envs × 128 points ~1.5 s, so students
and BC run 16 envs × 128 points: 300 iterations ~8 min, the 36 student and BC runs (6 categories) ~5 h.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from bidexhd.algorithms.evaluation_config import EVALUATION
from bidexhd.tasks.taskset import DEFAULT_TASKSET
from bidexhd.utils.config_checks import check_counts, check_number, check_sizes

Group = tuple[str, str, str]
TEACHER_ROWS = (("ippo", "none"), ("ppo", "none"), ("ippo", "no-stage1"), ("ippo", "no-gc"), ("ippo", "no-bonus"))


@dataclass(kw_only=True)
class ReproduceConfig:
    name: str
    """Preset name, recorded in the plan folder."""
    taskset: str = DEFAULT_TASKSET
    """Task-set file (`bidexhd tasks build`)."""
    groups: tuple[Group, ...] | None = None
    """Sub-task groups to run (None: every group with Train tasks in the task set)."""
    teacher_rows: tuple[tuple[str, str], ...] = TEACHER_ROWS
    """(algo, ablation) of the teacher rows of Table 1; ("ippo", "none") and ("ppo", "none") also feed the students."""
    teacher_num_envs: int = 64
    """Parallel worlds per teacher run."""
    teacher_iterations: int = 1500
    """PPO iterations per teacher run (8 steps of every env each)."""
    teacher_net: tuple[int, ...] = (256, 256, 128)
    """Teacher actor/critic widths."""
    teacher_optimizer: str = "adam"
    """Teacher optimiser: adam (public code, every measured CPU run) or adamw (the paper's appendix)."""
    teacher_assist_share: float = 0.5
    """Share of each teacher run over which the physics assist (EnvConfig.assist: gravity ×0 and friction ×3 at
    first) goes linearly to the true physics; 0: none (the paper). IPPO on (lift, vessel, figure) at 30
    CPU-minutes: Train r2 0.494 with it, 0.326 without (BENCHMARKS.md, "Physics assist")."""
    teacher_rollouts: int = 8
    """Control steps of every env per teacher iteration (TeacherConfig.rollouts; the public code's 8). More make
    each PPO update average over more episodes: the quickstart's residual teacher uses 32."""
    teacher_init_std: float = 0.64
    """Initial action std of every teacher (TeacherConfig.init_std: the public code's 0.64). A residual teacher
    starts from the replay and explores around it with a smaller one (the quickstart's 0.2)."""
    teacher_checkpoint_interval: int = 250
    """Iterations between teacher checkpoints: what an interrupted run loses at most."""
    student_teacher_algos: tuple[str, ...] = ("ippo", "ppo")
    """Which teachers students distil: ippo → BiDexHD-IPPO+DAgger, ppo → BiDexHD-PPO+DAgger."""
    k_values: tuple[int, ...] = (0, 1, 2, 5)
    """K of the IPPO-distilled students (the K table); PPO-distilled students use K = 5 only, as in the paper."""
    student_num_envs: int = 16
    """Parallel worlds per student and BC run."""
    student_iterations: int = 300
    """DAgger (and BC) iterations per run."""
    student_net: tuple[int, ...] = (512, 512, 256)
    """Student head widths after the PointNet embedding."""
    student_checkpoint_interval: int = 100
    """Iterations between student checkpoints."""
    student_points: int = 128
    """Points per object cloud (paper: 512); the student's cost grows with it."""
    bc: bool = True
    """Train the BC baseline of every category."""
    eval_episodes: int = EVALUATION.episodes
    """Evaluation episodes per task."""
    nthread: int | None = None
    """MuJoCo threads per run (None: all cores)."""
    device: str = "cpu"
    """Torch device of every learner (and of the Warp physics when env_overrides selects it)."""
    seed: int = 0
    """Seed of every run."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """EnvConfig overrides for every teacher (students inherit their teachers' env)."""
    rollouts: int = 3
    """Rollout GIFs in the report."""
    baselines: tuple[str, ...] = ("hold", "replay")
    """Policies that learn nothing, evaluated beside the rows on the same tasks (`bidexhd evaluate --baseline`):
    hold (zero delta actions) and replay (zero residual actions: the retargeted human motion, open loop)."""

    def __post_init__(self) -> None:
        self.groups = tuple(tuple(g) for g in self.groups) if self.groups is not None else None
        self.teacher_rows = tuple(tuple(r) for r in self.teacher_rows)
        for name in ("student_teacher_algos", "k_values", "teacher_net", "student_net", "baselines"):
            setattr(self, name, tuple(getattr(self, name)))
        check_counts(self, ("teacher_num_envs", "teacher_iterations", "teacher_rollouts", "student_num_envs",
                            "student_iterations", "student_points", "eval_episodes"))
        check_counts(self, ("teacher_checkpoint_interval", "student_checkpoint_interval", "rollouts", "seed"),
                     minimum=0)
        check_counts(self, ("nthread",), optional=True)
        check_number(self, "teacher_assist_share", minimum=0, maximum=1)
        check_number(self, "teacher_init_std", above=0)
        for name in ("teacher_net", "student_net"):
            check_sizes(self, name)
        unknown = [a for a in self.student_teacher_algos if (a, "none") not in self.teacher_rows]
        if unknown:
            raise ValueError(f"student_teacher_algos {unknown}: students need the ({unknown[0]}, none) teacher row")

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))  # tuples as lists, as config files hold them


PRESETS = {
    "paper": ReproduceConfig(name="paper", teacher_num_envs=15000, teacher_iterations=10000,
                             teacher_net=(1024, 1024, 512, 512), teacher_checkpoint_interval=500,
                             teacher_optimizer="adamw", teacher_assist_share=0.0,
                             student_num_envs=5000, student_iterations=5000, student_points=512,
                             student_net=(1024, 1024, 512, 512, 512, 256, 256), student_checkpoint_interval=500,
                             eval_episodes=10, device="cuda",
                             env_overrides={"backend": "warp", "include_targets": False}),
    "cpu": ReproduceConfig(name="cpu"),
}


def preset(name: str, **changes: Any) -> ReproduceConfig:
    if name not in PRESETS:
        raise ValueError(f"--config '{name}' is not one of {', '.join(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **changes)
