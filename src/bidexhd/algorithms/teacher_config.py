"""Typed configuration of one teacher run (paper §5.2, appendix B.5; public code `LeapHandGraspMultiPPO.yaml`)."""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from bidexhd.sim.env_config import ENV_DEFAULTS, EnvConfig, apply_overrides, former_defaults
from bidexhd.tasks.taskset import DEFAULT_TASKSET
from bidexhd.utils.config_checks import check_counts, check_number, check_sizes, config_from_mapping

Algo = Literal["ippo", "ppo", "mappo"]
"""The teacher algorithms (each has a builder in `agents.TEACHER_ALGORITHMS`)."""
ALGOS = typing.get_args(Algo)
ABLATIONS = {"none": {}, "no-stage1": {"use_stage1": False}, "no-gc": {"use_grasp_centre": False},
             "no-bonus": {"use_bonus": False}}
NET_PRESETS = {"paper": (1024, 1024, 512, 512), "cpu": (256, 256, 128), "tiny": (32, 32)}


@dataclass(kw_only=True)
class TeacherConfig:
    algo: Algo = "ippo"
    """ippo: one PPO learner per hand with its own critic (paper); ppo: one centralised learner over both
    hands' observations and the summed reward (BiDexHD-PPO baseline); mappo: per-hand actors with critics
    on the shared state (both observations side by side)."""
    taskset: str = DEFAULT_TASKSET
    """Task-set file (`bidexhd tasks build`)."""
    group: tuple[str, str, str] = ("pour", "vessel", "vessel")
    """Sub-task group (verb, tool, object); the teacher trains on the group's Train tasks, env i → task i mod M."""
    num_envs: int = 64
    """Parallel worlds. Paper: 15000 on an A100; 64 keeps a 2-core CPU busy without starving the learner."""
    nthread: int | None = None
    """MuJoCo rollout threads (None: all cores)."""
    iterations: int = 1000
    """PPO iterations; each collects `rollouts` steps of every env and then updates."""
    hidden_sizes: tuple[int, ...] = NET_PRESETS["paper"]
    """Actor and critic MLP widths: a preset (paper: 1024, 1024, 512, 512; cpu: 256, 256, 128; tiny: 32, 32) or
    widths like 256,128. On 2 CPU cores the paper net's update costs several times the env stepping of 64 envs."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Hidden-layer activation (paper: ELU)."""
    init_std: float = 0.64
    """Initial action std. The public code sets 0.8 but passes the variance as the Cholesky factor, so it explores
    with 0.8² = 0.64; we keep the exploration it was tuned with."""
    critic_warmup_iterations: int = 0
    """Ours, not in the paper: for this many first iterations only the critics learn; the policies and their
    log-stds stay at their initial values and the adaptive step size waits. With residual actions the initial
    policy is the replay, and updates steered by an untrained critic walk it away from the replay before the
    advantages mean anything (residual RL's critic burn-in)."""
    normalize_observations: bool = True
    """Standardise observations (and MAPPO's state) with skrl's RunningStandardScaler (public code: running
    mean/std on the observations)."""
    learning_rate: float = 3e-4
    """Adam step size at the start (paper and public code)."""
    critic_learning_rate: float | None = None
    """Ours, not in the paper: the critics' own fixed step size; None: they share the policies' KL-adaptive one
    (public code). On 2 cores the policies' KL keeps that step size at 1e-5–1e-4, which starves the critics."""
    optimizer: Literal["adam", "adamw"] = "adam"
    """adam: the public code's (and skrl's) Adam, which every measured CPU run used; adamw: the paper's appendix
    table (AdamW, torch's default weight decay 0.01), used by `reproduce --config paper`."""
    fused_optimizer: bool = True
    """Run the optimizer's update as one fused kernel (torch's `fused=True`) instead of a loop over the parameter
    tensors: the same update up to float rounding, ~4x cheaper per step on CPU (BENCHMARKS.md, "Teacher update
    cost"). Every run before session 9 used the loop."""
    kl_adaptive: bool = True
    """Adapt the step size to keep the KL per epoch near `desired_kl` (public code's adaptive schedule)."""
    desired_kl: float = 0.016
    """Target KL of the adaptive schedule: lr ÷1.5 above 2× it, ×1.5 below ½ of it."""
    min_lr: float = 1e-5
    """Lower bound of the adaptive step size (public code)."""
    max_lr: float = 1e-2
    """Upper bound of the adaptive step size (public code)."""
    discount: float = 0.96
    """γ (paper)."""
    gae_lambda: float = 0.95
    """GAE λ (paper)."""
    ratio_clip: float = 0.2
    """PPO ratio clip ε (paper)."""
    value_clip: float = 0.0
    """Clip of value updates; 0 disables it (public code: no value clipping)."""
    rollouts: int = 8
    """Control steps per env per iteration (paper: 8)."""
    learning_epochs: int = 5
    """Passes over each iteration's data (paper: 5)."""
    mini_batches: int = 4
    """Mini-batches per epoch (public code: 4)."""
    entropy_loss_scale: float = 1e-4
    """Entropy bonus weight (public code)."""
    value_loss_scale: float = 2.0
    """Weight of the value loss (public code)."""
    grad_norm_clip: float = 1.0
    """Global gradient-norm clip (public code: 1)."""
    time_limit_bootstrap: bool = False
    """Bootstrap values at time-outs (public code: no)."""
    checkpoint_interval: int = 500
    """Write a checkpoint every this many iterations (public code's save_interval); 0: only at the end."""
    cpu_budget_minutes: float | None = None
    """Stop (with a checkpoint) once the run's process CPU time, summed over resumes, reaches this; None: no
    limit. CPU time rather than wall time, so that budgets compare on a shared machine."""
    seed: int = 0
    """Seed of torch, numpy, Python and the env's reset noise."""
    ablation: Literal["none", "no-stage1", "no-gc", "no-bonus"] = "none"
    """Paper Table 4 ablations, mapped onto EnvConfig.reward (use_stage1 / use_grasp_centre / use_bonus)."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """EnvConfig fields to change, dotted for nested ones: {"episode_length": 200, "reward.gate": "or"}."""
    env_defaults: int = ENV_DEFAULTS
    """The generation of EnvConfig defaults the overrides apply to (`env_config.ENV_DEFAULTS`); a config saved before
    the field existed is generation 1, and `env_config` restores the defaults it ran under."""
    device: str = "cpu"
    """Torch device of the learner."""
    torch_threads: int | None = 1
    """Torch CPU threads (None: torch's default). 1 because MuJoCo's rollout threads and torch's OpenMP threads
    otherwise fight over the cores: on 2 cores an IPPO update of the cpu net took 237 ms with 1 thread and
    1630 ms with 2, and acting 19 ms against 100 ms."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo '{self.algo}' is not one of {', '.join(ALGOS)}")
        if self.optimizer not in ("adam", "adamw"):
            raise ValueError(f"TeacherConfig.optimizer '{self.optimizer}' is not adam or adamw")
        if self.ablation not in ABLATIONS:
            raise ValueError(f"ablation '{self.ablation}' is not one of {', '.join(ABLATIONS)}")
        self.group, self.hidden_sizes = tuple(self.group), tuple(int(h) for h in self.hidden_sizes)
        self._check_ranges()

    def _check_ranges(self) -> None:
        check_counts(self, ("num_envs", "iterations", "rollouts", "learning_epochs", "mini_batches"))
        check_counts(self, ("nthread", "torch_threads"), optional=True)
        check_counts(self, ("checkpoint_interval", "seed", "critic_warmup_iterations"), minimum=0)
        check_sizes(self, "hidden_sizes")
        for name in ("init_std", "learning_rate", "desired_kl", "min_lr", "ratio_clip"):
            check_number(self, name, above=0)
        check_number(self, "max_lr", minimum=self.min_lr)
        for name in ("discount", "gae_lambda"):
            check_number(self, name, minimum=0, maximum=1)
        for name in ("value_clip", "entropy_loss_scale", "value_loss_scale", "grad_norm_clip"):
            check_number(self, name, minimum=0)
        check_number(self, "cpu_budget_minutes", above=0, optional=True)
        check_number(self, "critic_learning_rate", above=0, optional=True)
        self.env_config()  # a bad --env override fails here, before the task set is read

    @property
    def group_name(self) -> str:
        return "_".join(self.group)

    def env_config(self) -> EnvConfig:
        """The EnvConfig this run trains in: ablation switches first, then explicit overrides."""
        config = EnvConfig(seed=self.seed)
        for name, value in ABLATIONS[self.ablation].items():
            setattr(config.reward, name, value)
        return apply_overrides(config, {**former_defaults(self.env_defaults), **self.env_overrides})

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str | None = None) -> TeacherConfig:
        return config_from_mapping(cls, {"env_defaults": 1, **data}, where)  # saved before env_defaults: 1

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)
