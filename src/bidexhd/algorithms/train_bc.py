"""Train the BC baseline of one category (paper §5.4): clone replayed demonstrations, evaluated like the students.

Read it top to bottom: set-up (seeds, the category's Train tasks, the dataset: collected by retargeting and replaying
the demonstrations, or loaded from RUN_DIR/bc_dataset.npz when a run resumes), then the loop: each iteration is one
pass of mini-batch regression over the dataset for both sides, followed by `rollouts` control steps of the BC policy
in `num_envs` worlds of the Train tasks, whose finished episodes give the r1/r2 columns of metrics.csv (BC itself
never learns from them). `BehaviourCloning` is that as a runner `Algorithm` (`runner.py` owns the run); the run
directory has the teachers' and students' layout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import torch

from bidexhd.algorithms.algorithm import RunSetup
from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.bc_dataset import BCDataset, collect_bc_dataset
from bidexhd.algorithms.dagger import imitation_loss
from bidexhd.algorithms.run_dir import resume_run_config
from bidexhd.algorithms.runner import TrainResult, train
from bidexhd.algorithms.student_policy import build_students, student_actions
from bidexhd.algorithms.student_run import category_groups, checkpoint_modules, group_tasks
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.tasks.fingerprint import task_digests
from bidexhd.tasks.taskset import TaskSet

DATASET = "bc_dataset.npz"


class BehaviourCloning:
    """Both sides' point-cloud policies regressed on the replayed demonstrations, as a runner `Algorithm`."""

    kind: ClassVar[str] = "bc"
    columns: ClassVar[tuple[str, ...]] = ("train_loss", "dataset_samples")
    progress: ClassVar[dict[str, str]] = {"loss": "train_loss"}
    update_first: ClassVar[bool] = True

    def __init__(self, config: BCConfig, setup: RunSetup):
        self.config, run_dir = config, setup.run_dir
        taskset = TaskSet.load(config.taskset)
        self.groups = list(config.groups) or category_groups(taskset, config.category, config.taskset)
        tasks = group_tasks(taskset, self.groups, "train")
        if not tasks:
            raise ValueError(f"{config.taskset}: the groups {self.groups} have no Train tasks")
        self.env_config, self.task_ids, self.rollouts = config.env_config(), [t.task_id for t in tasks], config.rollouts
        self.task_digests = task_digests(taskset, tasks)
        run_dir.mkdir(parents=True, exist_ok=True)
        if (run_dir / DATASET).exists():
            self.dataset = BCDataset.load(run_dir / DATASET)
        else:
            self.dataset = collect_bc_dataset(taskset, tasks, self.env_config, k_future=config.k_future,
                                              num_points=config.num_points, point_noise=config.point_noise,
                                              settle_steps=config.settle_steps, retarget=config.retarget,
                                              nthread=config.nthread, seed=config.seed,
                                              show_progress=setup.show_progress)
            self.dataset.save(run_dir / DATASET)
        self.students = build_students(PROPRIO_SIZE + 3 * config.k_future, config.num_points, config.hidden_sizes,
                                       config.activation).to(config.device)
        self.optimizer = torch.optim.AdamW(self.students.parameters(), lr=config.learning_rate,
                                           weight_decay=config.weight_decay)
        self._modules = checkpoint_modules(self.students, self.optimizer)
        if not setup.resumed:  # the normalisers see the whole dataset once: its statistics are fixed
            for k, side in enumerate(self.students):
                norm = self.students[side].norm
                norm.update(self.dataset.observations[:, k, : norm.mean.numel()])
        self.env = BimanualEnv(taskset, config.num_envs, nthread=config.nthread, config=self.env_config, tasks=tasks,
                               device=config.device) if config.rollouts else None
        self.view = self.env
        self.observer = (StudentObservations(self.env, config.k_future, config.num_points, config.point_noise,
                                             config.seed) if self.env else None)

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        return self._modules

    def run_info(self) -> dict[str, Any]:
        d = self.dataset
        return {"groups": self.groups, "dataset_samples": len(d.actions),
                "replay": dict(zip(d.task_ids, _per_task(d.replay_metrics, len(d.task_ids)), strict=True))}

    def checkpoint_fields(self) -> dict[str, Any]:
        return {"taskset": self.config.taskset, "teacher_config": self.config.env_recipe().to_dict(),
                "groups": self.groups}

    def start(self, iteration: int) -> None:
        if self.env:
            self.env.reset(seed=self.config.seed + iteration)

    def act(self, timestep: int) -> dict[str, torch.Tensor]:
        return student_actions(self.students, self.observer.observe())

    def process_step(self, timestep: int, actions: Any, transition: tuple) -> None:
        pass

    def update(self) -> dict[str, float]:
        """One pass of mini-batch regression over the dataset (before the iteration's steps measure it)."""
        config, dataset, losses = self.config, self.dataset, []
        samples = len(dataset.actions)
        self.students.train()
        for batch in torch.randperm(samples).split(config.batch_size):
            obs, act = dataset.observations[batch], dataset.actions[batch]
            loss = sum(imitation_loss(config, self.students[side](obs[:, k]), act[:, k])
                       for k, side in enumerate(self.students))
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.students.parameters(), config.grad_norm_clip)
            self.optimizer.step()
            losses.append(float(loss.detach()) / 2)
        self.students.eval()
        return {"train_loss": sum(losses) / len(losses), "dataset_samples": samples}


def train_bc(config: BCConfig, run_dir: str | Path, *, resume: bool = False, show_progress: bool = True) -> TrainResult:
    return train(BehaviourCloning, config, run_dir, resume=resume, show_progress=show_progress)


def resume_bc_config(run_dir: str | Path, **changes) -> BCConfig | None:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    return resume_run_config(run_dir, BCConfig, **changes)


def _per_task(metrics: dict[str, list[float]], count: int) -> list[dict[str, float]]:
    return [{k: v[i] for k, v in metrics.items()} for i in range(count)]
