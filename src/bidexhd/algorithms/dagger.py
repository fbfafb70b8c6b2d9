"""DAgger (paper Algorithm 1, policy distillation): the students act, each env's teacher labels, the students
regress the labels.

Per iteration every env runs `rollouts` control steps. At each step both sides' students see their point-cloud
observation and propose mean actions; the env's teacher (the one of its task's group) sees the state observation
and labels the step; with probability p the env executes the teacher's action instead of the student's (appendix
C: early on the students visit states that are irrelevant). Then `learning_epochs` passes of mini-batch MSE (or
Huber) regression over the iteration's (observation, label) pairs update both students with AdamW.

`action_mse` in metrics.csv is the students' error on the states they visited, measured before each update: the
imitation gap. r1/r2 come from the episodes the mixed policy finished (the students act in ~1 − p of the steps).

Under torchrun every rank runs this loop with its own `num_envs` envs (`distributed.py`): rank 0's initial
students are broadcast, gradients are averaged over the ranks before the clip, the normalisers see every rank's
batch, episodes and metrics are pooled, and only rank 0 writes the run directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from bidexhd.algorithms.algorithm import RunSetup
from bidexhd.algorithms.distributed import SINGLE_PROCESS, DistributedContext
from bidexhd.algorithms.runner import TrainResult, train
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.student_policy import build_students, student_actions
from bidexhd.algorithms.student_run import category_groups, checkpoint_modules, group_tasks
from bidexhd.algorithms.teacher_pool import TeacherPool, load_teacher_runs, shared_env_config
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.tasks.fingerprint import task_digests
from bidexhd.tasks.taskset import TaskSet

EXTRA_COLUMNS = ("action_mse", "train_loss", "expert_share")


def imitation_loss(config: StudentConfig, predicted: Tensor, label: Tensor) -> Tensor:
    if config.loss == "huber":
        return nn.functional.huber_loss(predicted, label, delta=config.huber_delta)
    return nn.functional.mse_loss(predicted, label)


def imitate(students: nn.ModuleDict, optimizer: torch.optim.Optimizer, observations: Tensor, labels: Tensor,
            config: StudentConfig, epochs: int, mini_batches: int,
            rank: DistributedContext = SINGLE_PROCESS) -> float:
    """Regress labels (T, 2N, 22) from student observations (T, 2N, size); the last epoch's mean loss (this
    rank's). In a distributed run every rank calls it with batches of the same size."""
    per_side = {side: (o.reshape(-1, o.shape[-1]), a.reshape(-1, a.shape[-1]))
                for side, o, a in zip(("left", "right"), observations.chunk(2, dim=1), labels.chunk(2, dim=1),
                                      strict=True)}
    for side, (obs, _) in per_side.items():
        students[side].norm.update(rank.all_rows(obs[:, :students[side].norm.mean.numel()]))
    samples, losses = per_side["left"][0].shape[0], []
    for _ in range(epochs):
        losses = []
        for batch in torch.randperm(samples).chunk(mini_batches):
            loss = sum(imitation_loss(config, students[side](obs[batch]), act[batch])
                       for side, (obs, act) in per_side.items())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            rank.average_gradients(students)
            nn.utils.clip_grad_norm_(students.parameters(), config.grad_norm_clip)
            optimizer.step()
            losses.append(float(loss.detach()) / 2)
    return sum(losses) / max(len(losses), 1)


class DAgger:
    """Point-cloud students distilled from their teachers, as a runner `Algorithm`."""

    kind: ClassVar[str] = "student"
    columns: ClassVar[tuple[str, ...]] = EXTRA_COLUMNS
    progress: ClassVar[dict[str, str]] = {"mse": "action_mse"}
    update_first: ClassVar[bool] = False

    def __init__(self, config: StudentConfig, setup: RunSetup):
        rank, self.config, self.rank, self.seed = setup.rank, config, setup.rank, setup.seed
        runs = load_teacher_runs(config.teachers)
        self.taskset_path = config.taskset or runs[0].config.taskset
        taskset = TaskSet.load(self.taskset_path)
        groups = category_groups(taskset, config.category, self.taskset_path)
        taught = [tuple(r.config.group) for r in runs]
        for run, group in zip(runs, taught, strict=True):
            if group not in groups:
                raise ValueError(f"{run.run_dir}: teaches group {group}, not one of category '{config.category}'")
        self.covered, self.uncovered = [g for g in groups if g in taught], [g for g in groups if g not in taught]
        if self.uncovered and rank.is_main:
            print(f"no teacher for {self.uncovered}: the student of '{config.category}' distils only {self.covered}")
        tasks = group_tasks(taskset, self.covered, "train")
        if not tasks:
            raise ValueError(f"{self.taskset_path}: the groups {self.covered} have no Train tasks")
        self.runs, self.task_ids, self.rollouts = runs, [t.task_id for t in tasks], config.rollouts
        self.task_digests = task_digests(taskset, tasks)
        self.env_config = shared_env_config(runs, config.seed)
        self.env = self.view = BimanualEnv(taskset, config.num_envs, nthread=rank.rollout_threads(config.nthread),
                                           config=self.env_config, tasks=rank.rank_tasks(tasks, config.num_envs),
                                           device=rank.device)
        with rank.frozen_skrl_agents():
            self.pool = TeacherPool(runs, self.env)
        self.observer = StudentObservations(self.env, config.k_future, config.num_points, config.point_noise, self.seed)
        self.students = build_students(PROPRIO_SIZE + 3 * config.k_future, config.num_points, config.hidden_sizes,
                                       config.activation).to(rank.device)
        rank.broadcast_module(self.students)
        # fused: one kernel over all parameters instead of a loop over them (~5x faster step on a CPU, same update)
        self.optimizer = torch.optim.AdamW(self.students.parameters(), lr=config.learning_rate,
                                           weight_decay=config.weight_decay, fused=True)
        self._modules = checkpoint_modules(self.students, self.optimizer)
        self.coin = torch.Generator()
        self.obs: dict[str, Tensor] = {}
        self._begin_iteration()

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        return self._modules

    def run_info(self) -> dict[str, Any]:
        return {"groups": self.covered, "groups_without_teacher": self.uncovered,
                "teachers": {"_".join(r.config.group): r.run_dir for r in self.runs}, "teacher_algos": self.pool.algos}

    def checkpoint_fields(self) -> dict[str, Any]:
        return {"taskset": str(self.taskset_path), "teacher_config": self.runs[0].config.to_dict(),
                "teacher_algos": self.pool.algos, "groups": self.covered}

    def start(self, iteration: int) -> None:
        self.coin.manual_seed(self.seed + iteration)
        self.obs, _ = self.env.reset(seed=self.seed + iteration)
        self.students.eval()

    def act(self, timestep: int) -> dict[str, Tensor]:
        student_obs = self.observer.observe()
        expert = self.pool.label(self.obs)
        proposed = student_actions(self.students, student_obs)
        take_expert = (torch.rand(self.env.num_envs, generator=self.coin) < self.config.expert_probability)[:, None]
        self.observations.append(student_obs)
        self.labels.append(torch.cat([expert["left"], expert["right"]]))
        self.squared_error += float(torch.cat([proposed[s] - expert[s] for s in expert]).square().mean())
        self.expert_steps += int(take_expert.sum())
        return {s: torch.where(take_expert, expert[s], proposed[s]) for s in expert}

    def process_step(self, timestep: int, actions: Any, transition: tuple) -> None:
        self.obs = transition[0]

    def update(self) -> dict[str, float]:
        config, steps = self.config, len(self.observations)
        self.students.train()
        train_loss = imitate(self.students, self.optimizer, torch.stack(self.observations), torch.stack(self.labels),
                             config, config.learning_epochs, config.mini_batches, self.rank)
        self.students.eval()
        metrics = {"action_mse": self.squared_error / steps, "train_loss": train_loss,
                   "expert_share": self.expert_steps / (self.env.num_envs * steps)}
        self._begin_iteration()
        return metrics

    def _begin_iteration(self) -> None:
        self.observations: list[Tensor] = []
        self.labels: list[Tensor] = []
        self.squared_error, self.expert_steps = 0.0, 0


def run_dagger(config: StudentConfig, run_dir: str | Path, *, resume: bool = False,
               show_progress: bool = True) -> TrainResult:
    return train(DAgger, config, run_dir, resume=resume, show_progress=show_progress)
