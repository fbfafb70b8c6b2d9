"""Train one BiDexHD teacher: one sub-task group, its Train tasks in parallel (env i → task i mod M).

`SkrlTeacher` is the one adapter between skrl's agents (IPPO, centralised PPO, MAPPO: `agents.py`) and the
runner (`runner.py`), which owns the run. Every iteration the runner drives the agent's act /
record_transition / post_interaction hooks for `rollouts` control steps of every env; skrl updates inside
post_interaction after the last step. We drive the hooks ourselves rather than skrl's trainer to own the progress
bar, the r1/r2 bookkeeping, the run directory, resumable checkpoints and Ctrl-C handling.

Under torchrun skrl averages the gradients over the ranks (`skrl_distributed.py` tells it the run) and the
observation scalers pool their statistics over the ranks.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import torch

from bidexhd.algorithms.agents import build_teacher
from bidexhd.algorithms.algorithm import RunSetup
from bidexhd.algorithms.run_dir import resume_run_config
from bidexhd.algorithms.runner import TrainResult, train
from bidexhd.algorithms.skrl_writer import resume_skrl_writer
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.fingerprint import task_digests
from bidexhd.tasks.taskset import TaskSet

__all__ = ["SkrlTeacher", "TrainResult", "resume_config", "train_teacher"]


class SkrlTeacher:
    """A skrl teacher agent as a runner `Algorithm`: it acts, records and learns through skrl's hooks."""

    kind: ClassVar[str] = "teacher"
    columns: ClassVar[tuple[str, ...]] = ()
    progress: ClassVar[dict[str, str]] = {}
    update_first: ClassVar[bool] = False

    def __init__(self, config: TeacherConfig, setup: RunSetup):
        rank, self.config, self.setup = setup.rank, config, setup
        taskset = TaskSet.load(config.taskset)
        tasks = taskset.select(config.group, "train")
        if not tasks:
            raise ValueError(f"group {config.group} has no Train tasks in {config.taskset}")
        self.env_config, self.task_ids, self.rollouts = config.env_config(), [t.task_id for t in tasks], config.rollouts
        self.task_digests = task_digests(taskset, tasks)
        self.env = BimanualEnv(taskset, config.num_envs, nthread=rank.rollout_threads(config.nthread),
                               config=self.env_config, tasks=rank.rank_tasks(tasks, config.num_envs),
                               device=rank.device)
        if rank.is_main:
            setup.run_dir.mkdir(parents=True, exist_ok=True)
        self.teacher = build_teacher(replace(config, device=rank.device), self.env, log_dir=setup.run_dir,
                                     write_interval=config.rollouts)
        self.teacher.agent.enable_training_mode(True)  # skrl agents store transitions and update only in training mode
        rank.pool_scaler_statistics(self.teacher.modules)
        self.view, self.timesteps = self.teacher.env, config.iterations * config.rollouts
        self.obs: Any = None
        self.states: Any = None

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        return self.teacher.modules

    def run_info(self) -> dict[str, Any]:
        return {}

    def checkpoint_fields(self) -> dict[str, Any]:
        return {}

    def start(self, iteration: int) -> None:
        if self.setup.resumed and self.setup.rank.is_main:
            resume_skrl_writer(self.teacher.agent, purge_step=iteration * self.rollouts + 1)
        self.env.control_steps = iteration * self.rollouts  # the physics assist's clock goes on where the run stopped
        self.obs, _ = self.view.reset(seed=self.setup.seed + iteration)
        self.states = self.view.state()

    def act(self, timestep: int) -> Any:
        agent = self.teacher.agent
        agent.pre_interaction(timestep=timestep, timesteps=self.timesteps)
        actions, _ = agent.act(self.obs, self.states, timestep=timestep, timesteps=self.timesteps)
        return actions

    def process_step(self, timestep: int, actions: Any, transition: tuple) -> None:
        next_obs, rewards, terminated, truncated, info = transition
        next_states = self.view.state()
        with torch.no_grad():
            self.teacher.agent.record_transition(
                observations=self.obs, states=self.states, actions=actions, rewards=rewards,
                next_observations=next_obs, next_states=next_states, terminated=terminated, truncated=truncated,
                infos=info, timestep=timestep, timesteps=self.timesteps)
        warming_up = timestep // self.rollouts < self.config.critic_warmup_iterations
        with self.teacher.critic_only() if warming_up else nullcontext():  # the update, after the iteration's last step
            self.teacher.agent.post_interaction(timestep=timestep, timesteps=self.timesteps)
        self.obs, self.states = next_obs, next_states

    def update(self) -> dict[str, float]:
        return {}  # skrl updated in post_interaction after the iteration's last step


def train_teacher(config: TeacherConfig, run_dir: str | Path, *, resume: bool = False,
                  show_progress: bool = True) -> TrainResult:
    return train(SkrlTeacher, config, run_dir, resume=resume, show_progress=show_progress)


def resume_config(run_dir: str | Path, **changes) -> TeacherConfig | None:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    return resume_run_config(run_dir, TeacherConfig, **changes)

