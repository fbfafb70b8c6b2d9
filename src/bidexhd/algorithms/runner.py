"""One runner for every training run (teachers, students, BC): it owns the run, an `Algorithm` what learns.

Read it top to bottom: set-up (the run directory's lock, the checkpoint to resume from, seeds, the algorithm,
its restored modules, r1/r2 windows, counters and RNGs, config.json, the metrics log), then the loop: each
iteration steps the algorithm's view `rollouts` times (act, step, process_step) and updates it, writes a
metrics.csv and TensorBoard row, checkpoints every `checkpoint_interval` iterations and stops when the
iterations or the CPU budget are spent, or at the end of the iteration in which Ctrl-C or SIGTERM came; a final
checkpoint is always written. Checkpoints are written atomically (`checkpoint.save_checkpoint`).

Resuming restores what the checkpoint holds (the algorithm's modules, the iteration and env-step counters, the
wall and CPU seconds so far, the r1/r2 windows, the RNGs); the envs start fresh episodes (seeded by seed +
iteration), so a resumed run matches an uninterrupted one in everything but the episodes that were in flight.

Under torchrun every rank runs this loop with its own envs (`distributed.py`): episodes and metrics are pooled
over the ranks, every rank stops at the same iteration, and only rank 0 writes the run directory.
"""

from __future__ import annotations

import random
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from bidexhd.algorithms.algorithm import Algorithm, AlgorithmClass, RunSetup
from bidexhd.algorithms.checkpoint import checkpoint_path, restore_modules, save_checkpoint, set_rng_state
from bidexhd.algorithms.distributed import init_distributed
from bidexhd.algorithms.interrupts import StopRequest
from bidexhd.algorithms.iteration_totals import IterationTotals
from bidexhd.algorithms.run_dir import open_run, write_run_config
from bidexhd.algorithms.run_lock import run_dir_lock
from bidexhd.algorithms.run_log import EpisodeStats, RunLog, metric_keys


class RunConfig(Protocol):
    """The config fields the runner reads (TeacherConfig, StudentConfig and BCConfig have them all)."""

    seed: int
    iterations: int
    checkpoint_interval: int
    cpu_budget_minutes: float | None
    num_envs: int
    device: str
    torch_threads: int | None

    def to_dict(self) -> dict[str, Any]: ...


@dataclass
class TrainResult:
    run_dir: Path
    checkpoint: Path
    iteration: int
    env_steps: int
    interrupted: bool
    metrics: dict[str, float]


def seed_everything(seed: int, torch_threads: int | None) -> None:
    if torch_threads:
        torch.set_num_threads(torch_threads)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def train(algorithm: AlgorithmClass, config: RunConfig, run_dir: str | Path, *, resume: bool = False,
          show_progress: bool = True) -> TrainResult:
    """Train `algorithm(config, setup)` into `run_dir`, holding its lock; `resume` continues from its newest
    checkpoint that loads (a fresh run without one)."""
    run_dir = Path(run_dir)
    rank = init_distributed(config.device)  # rank 0 of 1 unless started by torchrun
    with run_dir_lock(run_dir, rank):
        checkpoint = open_run(run_dir, config, algorithm.kind, resume, writer=rank.is_main)
        seed_everything(rank.seed(config.seed), config.torch_threads)  # the ranks explore differently
        setup = RunSetup(rank, run_dir, rank.seed(config.seed), checkpoint is not None, show_progress)
        return _Run(algorithm(config, setup), config, setup, checkpoint).loop()


class _Run:
    """One run's state between set-up and the final checkpoint."""

    def __init__(self, algorithm: Algorithm, config: RunConfig, setup: RunSetup, checkpoint: dict | None):
        self.algorithm, self.config, self.setup, self.rank = algorithm, config, setup, setup.rank
        self.stats = EpisodeStats(metric_keys(algorithm.env_config.thresholds), window=max(200, config.num_envs))
        self.start, self.env_steps, self.wall_before, self.cpu_before = 0, 0, 0.0, 0.0
        if checkpoint is not None:
            restore_modules(algorithm.modules, checkpoint["modules"])
            self.stats.load_state_dict(checkpoint["stats"])
            self.start, self.env_steps = checkpoint["iteration"], checkpoint["env_steps"]
            self.wall_before, self.cpu_before = checkpoint["wall_s"], checkpoint.get("cpu_s", 0.0)
            set_rng_state(checkpoint["rng"])  # last: building the algorithm drew from the RNGs
            if self.rank.rank:  # the checkpoint holds rank 0's generators: the others must not explore as it does
                seed_everything(setup.seed + self.start, None)
        # every rank must resume from the same checkpoint: across nodes --out must be on a filesystem they all see
        self.rank.check_same("the iteration to start from (is --out on a filesystem every node sees?)", self.start)
        self.log = None
        if self.rank.is_main:
            write_run_config(setup.run_dir, algorithm.kind, config, asdict(algorithm.env_config),
                             algorithm.task_ids, task_digests=algorithm.task_digests, **algorithm.run_info(),
                             world_size=self.rank.world_size)
            # CPU seconds of this process (all its threads): on a shared machine a fairer clock than wall time
            self.log = RunLog(setup.run_dir, self.stats.keys, start=self.start,
                              extra=(*algorithm.columns, "cpu_s"), start_step=self.env_steps)
        self.t0, self.c0, self.terms = 0.0, 0.0, {}  # the clocks start with the loop

    def wall_s(self) -> float:
        return self.wall_before + time.perf_counter() - self.t0

    def cpu_s(self) -> float:
        return self.cpu_before + time.process_time() - self.c0

    def save(self, iteration: int) -> Path:
        a = self.algorithm
        return save_checkpoint(checkpoint_path(self.setup.run_dir, iteration), a.modules, policy=a.kind,
                               config=self.config.to_dict(), **a.checkpoint_fields(), tasks=a.task_ids,
                               task_digests=a.task_digests,
                               iteration=iteration, env_steps=self.env_steps, wall_s=self.wall_s(), cpu_s=self.cpu_s(),
                               stats=self.stats.state_dict())

    def loop(self) -> TrainResult:
        a, config, rank = self.algorithm, self.config, self.rank
        a.start(self.start)
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        completed, saved, interrupted = self.start, None, False
        bar = tqdm(total=config.iterations, initial=self.start, disable=not (self.setup.show_progress and rank.is_main),
                   unit="it", dynamic_ncols=True)
        with StopRequest() as stop:  # Ctrl-C / SIGTERM: finish this iteration, save, return
            try:
                for iteration in range(self.start, config.iterations):
                    row = self.iteration(iteration)
                    completed, self.env_steps = iteration + 1, row["env_steps"]
                    if self.log is not None:
                        self.log.row(row, self.terms)
                    bar.update(1)
                    bar.set_postfix(fps=f"{row['fps']:.0f}", env_fps=f"{row['env_fps']:.0f}",
                                    r1=f"{row['r1@0.1']:.3f}", r2=f"{row['r2@0.1']:.3f}",
                                    **{label: f"{row[column]:.4f}" for label, column in a.progress.items()},
                                    eps=self.stats.episodes, refresh=False)
                    if rank.is_main and config.checkpoint_interval > 0 and completed % config.checkpoint_interval == 0:
                        saved = self.save(completed)
                    if rank.any_rank(stop.requested):  # a stop asked on any rank stops all at the same iteration
                        interrupted = True
                        break
                    if self.budget_spent(row["cpu_s"]):
                        break
            except KeyboardInterrupt:
                # a second signal, or an interrupt from inside a step: the modules hold the last update's weights,
                # unless it came during that update
                interrupted = True
            finally:
                for resource in (bar, self.log, a.env):
                    if resource is not None:
                        resource.close()
        return TrainResult(self.setup.run_dir, self.final_checkpoint(completed, saved, interrupted), completed,
                           self.env_steps, interrupted, self.stats.means())

    def iteration(self, iteration: int) -> dict[str, Any]:
        """Run one iteration (steps and update); its metrics.csv row. Sets `self.terms` (its reward terms)."""
        a, rank = self.algorithm, self.rank
        began, totals = time.perf_counter(), IterationTotals()
        metrics = a.update() if a.update_first else {}
        for step in range(a.rollouts):
            timestep = iteration * a.rollouts + step
            with torch.no_grad():
                actions = a.act(timestep)
                stepped = time.perf_counter()
                transition = a.view.step(actions)
                env_time = time.perf_counter() - stepped
            a.process_step(timestep, actions, transition)
            totals.add(transition[-1], env_time)
        if not a.update_first:
            metrics = a.update()
        steps = (a.env.num_envs if a.env is not None else 0) * a.rollouts  # this rank's
        row = totals.row(rank, self.stats, completed=iteration + 1, env_steps=self.env_steps + steps * rank.world_size,
                         wall_s=self.wall_s(), env_steps_per_iteration=steps, elapsed=time.perf_counter() - began)
        row.update(rank.averaged(metrics), cpu_s=self.cpu_s())
        self.terms = totals.term_means(rank)
        return row

    def budget_spent(self, cpu_s: float) -> bool:
        """Whether rank 0's CPU time reached the budget; every rank gets rank 0's answer, so all stop together."""
        budget = self.config.cpu_budget_minutes
        return budget is not None and self.rank.any_rank(self.rank.is_main and cpu_s >= 60.0 * budget)

    def final_checkpoint(self, completed: int, saved: Path | None, interrupted: bool) -> Path:
        """Save iteration `completed` unless the loop just did; every rank returns the path rank 0 wrote."""
        rank, last = self.rank, checkpoint_path(self.setup.run_dir, completed)
        if interrupted and rank.is_main:
            print(f"stopped: checkpoint at iteration {completed}")
        if not rank.is_main:
            saved = last
        elif saved != last:
            saved = self.save(completed)
        if not interrupted:  # after an interrupt the ranks may stand at different steps: a barrier could hang
            rank.barrier()
        return saved

