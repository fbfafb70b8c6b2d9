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

import time
from pathlib import Path

import torch
from torch import Tensor, nn
from tqdm import tqdm

from bidexhd.algorithms.checkpoint import checkpoint_path, save_checkpoint
from bidexhd.algorithms.distributed import SINGLE_PROCESS, DistributedContext, init_distributed
from bidexhd.algorithms.env_adapters import finite
from bidexhd.algorithms.interrupts import StopRequest
from bidexhd.algorithms.run_end import close_all, end_iteration, final_checkpoint, pooled_row
from bidexhd.algorithms.run_lock import locks_run_dir
from bidexhd.algorithms.run_log import EpisodeStats, RunLog, metric_keys
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.student_policy import build_students, student_actions
from bidexhd.algorithms.student_run import (
    category_groups,
    checkpoint_modules,
    group_tasks,
    open_run,
    restore_run,
    write_run_config,
)
from bidexhd.algorithms.teacher_pool import TeacherPool, load_teacher_runs, shared_env_config
from bidexhd.algorithms.train_teacher import TrainResult, _seed_everything
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.student_observations import StudentObservations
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


@locks_run_dir
def run_dagger(config: StudentConfig, run_dir: str | Path, *, resume: bool = False,
               show_progress: bool = True) -> TrainResult:
    run_dir = Path(run_dir)
    rank = init_distributed(config.device)  # rank 0 of 1 unless started by torchrun
    checkpoint = open_run(run_dir, config, "student", resume, writer=rank.is_main)

    # ---- set-up: seeds, teachers, env of the category's Train tasks, students ----------------------------
    seed = rank.seed(config.seed)  # the ranks explore differently
    _seed_everything(seed, config.torch_threads)
    runs = load_teacher_runs(config.teachers)
    taskset_path = config.taskset or runs[0].config.taskset
    taskset = TaskSet.load(taskset_path)
    groups = category_groups(taskset, config.category, taskset_path)
    taught = [tuple(r.config.group) for r in runs]
    for run, group in zip(runs, taught, strict=True):
        if group not in groups:
            raise ValueError(f"{run.run_dir}: teaches group {group}, not one of category '{config.category}'")
    covered, uncovered = [g for g in groups if g in taught], [g for g in groups if g not in taught]
    if uncovered and rank.is_main:
        print(f"no teacher for {uncovered}: the student of '{config.category}' distils only {covered}")
    tasks = group_tasks(taskset, covered, "train")
    if not tasks:
        raise ValueError(f"{taskset_path}: the groups {covered} have no Train tasks")
    env_config = shared_env_config(runs, config.seed)
    env = BimanualEnv(taskset, config.num_envs, nthread=rank.rollout_threads(config.nthread), config=env_config,
                      tasks=rank.rank_tasks(tasks, config.num_envs), device=rank.device)
    with rank.frozen_skrl_agents():
        pool = TeacherPool(runs, env)
    observer = StudentObservations(env, config.k_future, config.num_points, config.point_noise, seed)
    students = build_students(PROPRIO_SIZE + 3 * config.k_future, config.num_points, config.hidden_sizes,
                              config.activation).to(rank.device)
    rank.broadcast_module(students)
    # fused: one kernel over all parameters instead of a loop over them (~5x faster step on a CPU, same update)
    optimizer = torch.optim.AdamW(students.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay,
                                  fused=True)
    modules = checkpoint_modules(students, optimizer)
    stats = EpisodeStats(metric_keys(env_config.thresholds), window=max(200, config.num_envs))
    start, env_steps, wall_before = restore_run(checkpoint, modules, stats)
    if checkpoint is not None and rank.rank:  # the checkpoint holds rank 0's generators: explore differently
        _seed_everything(seed + start, None)
    # every rank must resume from the same checkpoint: across nodes --out must be on a filesystem they all see
    rank.check_same("the iteration to start from (is --out on a filesystem every node sees?)", start)
    log = None
    if rank.is_main:
        write_run_config(run_dir, "student", config, env_config, tasks, groups=covered,
                         groups_without_teacher=uncovered, teachers={"_".join(r.config.group): r.run_dir for r in runs},
                         teacher_algos=pool.algos, world_size=rank.world_size)
        log = RunLog(run_dir, stats.keys, start=start, extra=EXTRA_COLUMNS, start_step=env_steps)
    coin = torch.Generator().manual_seed(seed + start)

    def save(iteration: int) -> Path:
        return save_checkpoint(checkpoint_path(run_dir, iteration), modules, policy="student", config=config.to_dict(),
                               taskset=str(taskset_path), teacher_config=runs[0].config.to_dict(),
                               teacher_algos=pool.algos, groups=covered, tasks=[t.task_id for t in tasks],
                               iteration=iteration, env_steps=env_steps, stats=stats.state_dict(),
                               wall_s=wall_before + time.perf_counter() - t0)

    # ---- the loop ----------------------------------------------------------------------------------------
    n = env.num_envs
    obs, _ = env.reset(seed=seed + start)
    t0, completed, saved, interrupted = time.perf_counter(), start, None, False
    bar = tqdm(total=config.iterations, initial=start, disable=not (show_progress and rank.is_main), unit="it",
               dynamic_ncols=True)
    with StopRequest() as stop:
        try:
            for iteration in range(start, config.iterations):
                began, env_time, blowups, reward_sum = time.perf_counter(), 0.0, 0, 0.0
                observations, labels, squared_error, expert_steps, finished = [], [], 0.0, 0, []
                students.eval()
                for _ in range(config.rollouts):
                    student_obs = observer.observe()
                    expert = pool.label(obs)
                    with torch.no_grad():
                        proposed = student_actions(students, student_obs)
                    take_expert = (torch.rand(n, generator=coin) < config.expert_probability)[:, None]
                    executed = {s: torch.where(take_expert, expert[s], proposed[s]) for s in expert}
                    observations.append(student_obs)
                    labels.append(torch.cat([expert["left"], expert["right"]]))
                    squared_error += float(torch.cat([proposed[s] - expert[s] for s in expert]).square().mean())
                    expert_steps += int(take_expert.sum())
                    stepped = time.perf_counter()
                    obs, rewards, _, _, info = env.step(executed)
                    env_time += time.perf_counter() - stepped
                    if info.get("episode"):
                        finished.append(info["episode"])
                    blowups += info["blowups"]
                    reward_sum += float(sum(finite(r).mean() for r in rewards.values()))
                students.train()
                train_loss = imitate(students, optimizer, torch.stack(observations), torch.stack(labels), config,
                                     config.learning_epochs, config.mini_batches, rank)
                completed, env_steps = iteration + 1, env_steps + n * config.rollouts * rank.world_size
                row = {**pooled_row(rank, stats, finished, completed=completed, env_steps=env_steps,
                                    wall_s=wall_before + time.perf_counter() - t0, steps=n * config.rollouts,
                                    blowups=blowups, env_time=env_time, elapsed=time.perf_counter() - began),
                       **rank.averaged({"mean_reward": reward_sum / config.rollouts,
                                        "action_mse": squared_error / config.rollouts, "train_loss": train_loss,
                                        "expert_share": expert_steps / (n * config.rollouts)})}
                if log is not None:
                    log.row(row, {})
                bar.update(1)
                bar.set_postfix(fps=f"{row['fps']:.0f}", r1=f"{row['r1@0.1']:.3f}", r2=f"{row['r2@0.1']:.3f}",
                                mse=f"{row['action_mse']:.4f}", eps=stats.episodes, refresh=False)
                saved, stopping = end_iteration(rank, config.checkpoint_interval, completed, saved, save,
                                                stop.requested)
                if stopping:
                    interrupted = True
                    break
        except KeyboardInterrupt:
            interrupted = True
        finally:
            close_all(bar, log, env)
    saved = final_checkpoint(rank, run_dir, completed, saved, save, interrupted)
    return TrainResult(run_dir, saved, completed, env_steps, interrupted, stats.means())
