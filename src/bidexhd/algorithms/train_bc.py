"""Train the BC baseline of one category (paper §5.4): clone replayed demonstrations, evaluated like the students.

Read it top to bottom: set-up (seeds, the category's Train tasks, the dataset: collected by retargeting and replaying
the demonstrations, or loaded from RUN_DIR/bc_dataset.npz when a run resumes), then the loop: each iteration is one
pass of mini-batch regression over the dataset for both sides, followed by `rollouts` control steps of the BC policy
in `num_envs` worlds of the Train tasks, whose finished episodes give the r1/r2 columns of metrics.csv (BC itself
never learns from them). The run directory has the teachers' and students' layout.
"""

from __future__ import annotations

import time
from contextlib import closing, nullcontext
from pathlib import Path

import torch
from tqdm import tqdm

from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.bc_dataset import BCDataset, collect_bc_dataset
from bidexhd.algorithms.checkpoint import checkpoint_path, save_checkpoint
from bidexhd.algorithms.dagger import imitation_loss
from bidexhd.algorithms.env_adapters import finite
from bidexhd.algorithms.interrupts import StopRequest
from bidexhd.algorithms.run_lock import locks_run_dir
from bidexhd.algorithms.run_log import EpisodeStats, RunLog, metric_keys
from bidexhd.algorithms.student_policy import build_students, student_actions
from bidexhd.algorithms.student_run import (
    category_groups,
    checkpoint_modules,
    group_tasks,
    open_run,
    restore_run,
    resume_run_config,
    write_run_config,
)
from bidexhd.algorithms.train_teacher import TrainResult, _seed_everything
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.tasks.taskset import TaskSet

DATASET = "bc_dataset.npz"


@locks_run_dir
def train_bc(config: BCConfig, run_dir: str | Path, *, resume: bool = False, show_progress: bool = True) -> TrainResult:
    run_dir = Path(run_dir)
    checkpoint = open_run(run_dir, config, "bc", resume)

    # ---- set-up: seeds, tasks, dataset, policy, the env that measures r1/r2 -------------------------------
    _seed_everything(config.seed, config.torch_threads)
    taskset = TaskSet.load(config.taskset)
    groups = list(config.groups) or category_groups(taskset, config.category, config.taskset)
    tasks = group_tasks(taskset, groups, "train")
    if not tasks:
        raise ValueError(f"{config.taskset}: the groups {groups} have no Train tasks")
    env_config = config.env_config()
    run_dir.mkdir(parents=True, exist_ok=True)
    if (run_dir / DATASET).exists():
        dataset = BCDataset.load(run_dir / DATASET)
    else:
        dataset = collect_bc_dataset(taskset, tasks, env_config, k_future=config.k_future,
                                     num_points=config.num_points, point_noise=config.point_noise,
                                     settle_steps=config.settle_steps, retarget=config.retarget,
                                     nthread=config.nthread, seed=config.seed, show_progress=show_progress)
        dataset.save(run_dir / DATASET)
    students = build_students(PROPRIO_SIZE + 3 * config.k_future, config.num_points, config.hidden_sizes,
                              config.activation).to(config.device)
    optimizer = torch.optim.AdamW(students.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    modules = checkpoint_modules(students, optimizer)
    stats = EpisodeStats(metric_keys(env_config.thresholds), window=max(200, config.num_envs))
    start, env_steps, wall_before = restore_run(checkpoint, modules, stats)
    if checkpoint is None:  # the normalisers see the whole dataset once: its statistics are fixed
        for k, side in enumerate(students):
            students[side].norm.update(dataset.observations[:, k, : students[side].norm.mean.numel()])
    write_run_config(run_dir, "bc", config, env_config, tasks, groups=groups, dataset_samples=len(dataset.actions),
                     replay=dict(zip(dataset.task_ids, _per_task(dataset.replay_metrics, len(dataset.task_ids)),
                                     strict=True)))
    env = BimanualEnv(taskset, config.num_envs, nthread=config.nthread, config=env_config, tasks=tasks,
                      device=config.device) if config.rollouts else None
    observer = (StudentObservations(env, config.k_future, config.num_points, config.point_noise, config.seed)
                if env else None)
    log = RunLog(run_dir, stats.keys, start=start, extra=("train_loss", "dataset_samples"), start_step=env_steps)

    def save(iteration: int) -> Path:
        return save_checkpoint(checkpoint_path(run_dir, iteration), modules, policy="bc", config=config.to_dict(),
                               taskset=config.taskset, teacher_config=config.env_recipe().to_dict(), groups=groups,
                               tasks=[t.task_id for t in tasks],
                               iteration=iteration, env_steps=env_steps, stats=stats.state_dict(),
                               wall_s=wall_before + time.perf_counter() - t0)

    # ---- the loop ----------------------------------------------------------------------------------------
    if env:
        env.reset(seed=config.seed + start)
    samples = len(dataset.actions)
    t0, completed, saved, interrupted = time.perf_counter(), start, None, False
    bar = tqdm(total=config.iterations, initial=start, disable=not show_progress, unit="it", dynamic_ncols=True)
    # Ctrl-C / SIGTERM: finish the iteration, save, return; the bar, the log and the env close however it ends
    with StopRequest() as stop, closing(bar), closing(log), closing(env) if env else nullcontext():
        try:
            for iteration in range(start, config.iterations):
                began, losses = time.perf_counter(), []
                students.train()
                for batch in torch.randperm(samples).split(config.batch_size):
                    obs, act = dataset.observations[batch], dataset.actions[batch]
                    loss = sum(imitation_loss(config, students[side](obs[:, k]), act[:, k])
                               for k, side in enumerate(students))
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(students.parameters(), config.grad_norm_clip)
                    optimizer.step()
                    losses.append(float(loss.detach()) / 2)
                students.eval()
                stepped, env_time, reward_sum, blowups = time.perf_counter(), 0.0, 0.0, 0
                for _ in range(config.rollouts):
                    with torch.no_grad():
                        _, rewards, _, _, info = env.step(student_actions(students, observer.observe()))
                    stats.add(info.get("episode"))
                    blowups += info["blowups"]
                    reward_sum += float(sum(finite(r).mean() for r in rewards.values()))
                env_time = time.perf_counter() - stepped
                completed, env_steps = iteration + 1, env_steps + config.num_envs * config.rollouts
                elapsed, means, steps = time.perf_counter() - began, stats.means(), config.num_envs * config.rollouts
                row = {"iteration": completed, "env_steps": env_steps, "wall_s": wall_before + time.perf_counter() - t0,
                       "episodes": stats.episodes, **means, "mean_reward": reward_sum / max(config.rollouts, 1),
                       "blowups": blowups, "env_fps": steps / max(env_time, 1e-9), "fps": steps / max(elapsed, 1e-9),
                       "train_loss": sum(losses) / len(losses), "dataset_samples": samples}
                log.row(row, {})
                bar.update(1)
                bar.set_postfix(loss=f"{row['train_loss']:.4f}", r1=f"{means['r1@0.1']:.3f}",
                                r2=f"{means['r2@0.1']:.3f}", eps=stats.episodes, refresh=False)
                if config.checkpoint_interval > 0 and completed % config.checkpoint_interval == 0:
                    saved = save(completed)
                if stop.requested:
                    interrupted = True
                    break
        except KeyboardInterrupt:  # a second signal: stop at once, with the last finished update's weights
            interrupted = True
    if interrupted:
        print(f"stopped: checkpoint at iteration {completed}")
    last = checkpoint_path(run_dir, completed)
    saved = saved if saved == last else save(completed)
    return TrainResult(run_dir, saved, completed, env_steps, interrupted, stats.means())


def resume_bc_config(run_dir: str | Path, **changes) -> BCConfig | None:
    """The config of the run's latest checkpoint with `changes` (iterations, checkpoint_interval); None if none."""
    return resume_run_config(run_dir, BCConfig, **changes)


def _per_task(metrics: dict[str, list[float]], count: int) -> list[dict[str, float]]:
    return [{k: v[i] for k, v in metrics.items()} for i in range(count)]
