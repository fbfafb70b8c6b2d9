"""Train one BiDexHD teacher: one sub-task group, its Train tasks in parallel (env i → task i mod M).

Read it top to bottom: set-up (seeds, env, skrl agent, run directory, resume), then the loop: every
iteration collects `rollouts` control steps of every env through the agent's act / record_transition /
post_interaction hooks (skrl updates inside post_interaction after the last step), then logs and
checkpoints. We drive the hooks ourselves rather than skrl's trainer to own the progress bar, the r1/r2
bookkeeping, the run directory, resumable checkpoints and Ctrl-C handling.

Resuming restores weights, optimisers, normalisers, schedulers, the iteration and env-step counters, the
r1/r2 windows and the RNGs; the envs themselves start fresh episodes (seeded by seed + iteration), so a
resumed run matches an uninterrupted one in everything but the episodes that were in flight.

Under torchrun every rank runs this loop with its own `num_envs` envs (`distributed.py`): skrl averages the
gradients, episodes and metrics are pooled over the ranks, and only rank 0 writes the run directory.
"""

from __future__ import annotations

import json
import random
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import skrl
import torch
from tqdm import tqdm

from bidexhd.algorithms.agents import build_teacher
from bidexhd.algorithms.checkpoint import (
    checkpoint_path,
    latest_checkpoint,
    newest_loadable_checkpoint,
    restore_modules,
    save_checkpoint,
    set_rng_state,
)
from bidexhd.algorithms.distributed import init_distributed
from bidexhd.algorithms.env_adapters import finite
from bidexhd.algorithms.interrupts import StopRequest
from bidexhd.algorithms.run_end import close_all, end_iteration, final_checkpoint, pooled_row
from bidexhd.algorithms.run_lock import locks_run_dir
from bidexhd.algorithms.run_log import EpisodeStats, RunLog, metric_keys
from bidexhd.algorithms.skrl_writer import resume_skrl_writer
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import TaskSet

# fields a resumed run may change: it can be extended (in iterations or CPU time) and checkpoint more or less often
RESUMABLE_CHANGES = ("iterations", "checkpoint_interval", "cpu_budget_minutes")


@dataclass
class TrainResult:
    run_dir: Path
    checkpoint: Path
    iteration: int
    env_steps: int
    interrupted: bool
    metrics: dict[str, float]


def resume_config(run_dir: str | Path, **changes) -> TeacherConfig | None:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    found = newest_loadable_checkpoint(run_dir)
    if found is None:
        return None
    config = TeacherConfig.from_dict(found[1]["config"])
    return replace(config, **{k: v for k, v in changes.items() if v is not None and k in RESUMABLE_CHANGES})


@locks_run_dir
def train_teacher(config: TeacherConfig, run_dir: str | Path, *, resume: bool = False,
                  show_progress: bool = True) -> TrainResult:
    run_dir = Path(run_dir)
    rank = init_distributed(config.device)  # rank 0 of 1 unless started by torchrun
    if latest_checkpoint(run_dir) is not None and not resume:
        raise ValueError(f"{run_dir} already holds checkpoints: pass --resume, or choose another --out")
    found = newest_loadable_checkpoint(run_dir, set_aside=rank.is_main) if resume else None
    checkpoint = found[1] if found else None
    if checkpoint is not None:
        _check_same_run(config, TeacherConfig.from_dict(checkpoint["config"]))

    # ---- set-up: seeds, env of the group's Train tasks, agent ------------------------------------------
    _seed_everything(rank.seed(config.seed), config.torch_threads)
    taskset = TaskSet.load(config.taskset)
    tasks = taskset.select(config.group, "train")
    if not tasks:
        raise ValueError(f"group {config.group} has no Train tasks in {config.taskset}")
    env_config = config.env_config()
    env = BimanualEnv(taskset, config.num_envs, nthread=rank.rollout_threads(config.nthread), config=env_config,
                      tasks=rank.rank_tasks(tasks, config.num_envs), device=rank.device)
    if rank.is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
    teacher = build_teacher(replace(config, device=rank.device), env, log_dir=run_dir, write_interval=config.rollouts)
    teacher.agent.enable_training_mode(True)  # skrl agents store transitions and update only in training mode
    rank.pool_scaler_statistics(teacher.modules)
    stats = EpisodeStats(metric_keys(env_config.thresholds), window=max(200, config.num_envs))
    start, env_steps, wall_before, cpu_before = 0, 0, 0.0, 0.0
    if checkpoint is not None:
        restore_modules(teacher.modules, checkpoint["modules"])
        stats.load_state_dict(checkpoint["stats"])
        start, env_steps, wall_before = checkpoint["iteration"], checkpoint["env_steps"], checkpoint["wall_s"]
        cpu_before = checkpoint.get("cpu_s", 0.0)
        set_rng_state(checkpoint["rng"])  # last: building the agent above drew from the RNGs
        if rank.rank:  # the checkpoint holds rank 0's generators: the others must not explore as it does
            _seed_everything(rank.seed(config.seed) + start, None)
        if rank.is_main:
            resume_skrl_writer(teacher.agent, purge_step=start * config.rollouts + 1)
    # every rank must resume from the same checkpoint: across nodes --out must be on a filesystem they all see
    rank.check_same("the iteration to start from (is --out on a filesystem every node sees?)", start)
    log = None
    if rank.is_main:
        (run_dir / "config.json").write_text(json.dumps(
            {"teacher": config.to_dict(), "env": asdict(env_config), "tasks": [t.task_id for t in tasks],
             "world_size": rank.world_size, "versions": {"skrl": skrl.__version__, "torch": torch.__version__}},
            indent=2, default=list))
        # CPU seconds of this process (all its threads): on a shared machine a fairer clock than wall time
        log = RunLog(run_dir, stats.keys, start=start, extra=("cpu_s",), start_step=env_steps)

    def save(iteration: int) -> Path:
        return save_checkpoint(checkpoint_path(run_dir, iteration), teacher.modules, config=config.to_dict(),
                               tasks=[t.task_id for t in tasks], iteration=iteration, env_steps=env_steps,
                               wall_s=wall_before + time.perf_counter() - t0,
                               cpu_s=cpu_before + time.process_time() - c0, stats=stats.state_dict())

    # ---- the loop ----------------------------------------------------------------------------------------
    agent, timesteps = teacher.agent, config.iterations * config.rollouts
    env.control_steps = start * config.rollouts  # the physics assist's clock goes on where the run stopped
    obs, _ = teacher.env.reset(seed=rank.seed(config.seed) + start)
    states = teacher.env.state()
    t0, c0, completed, saved, interrupted = time.perf_counter(), time.process_time(), start, None, False
    steps_per_iteration = config.num_envs * config.rollouts  # per rank
    bar = tqdm(total=config.iterations, initial=start, disable=not (show_progress and rank.is_main), unit="it",
               dynamic_ncols=True)
    with StopRequest() as stop:  # Ctrl-C / SIGTERM: finish this iteration, save, return
        try:
            for iteration in range(start, config.iterations):
                began, env_time, blowups, reward_sum, terms, finished = time.perf_counter(), 0.0, 0, 0.0, {}, []
                for step in range(config.rollouts):
                    timestep = iteration * config.rollouts + step
                    agent.pre_interaction(timestep=timestep, timesteps=timesteps)
                    with torch.no_grad():
                        actions, _ = agent.act(obs, states, timestep=timestep, timesteps=timesteps)
                        stepped = time.perf_counter()
                        next_obs, rewards, terminated, truncated, info = teacher.env.step(actions)
                        next_states = teacher.env.state()
                        env_time += time.perf_counter() - stepped
                        agent.record_transition(observations=obs, states=states, actions=actions, rewards=rewards,
                                                next_observations=next_obs, next_states=next_states,
                                                terminated=terminated, truncated=truncated, infos=info,
                                                timestep=timestep, timesteps=timesteps)
                    agent.post_interaction(timestep=timestep, timesteps=timesteps)  # the update, after the last step
                    obs, states = next_obs, next_states
                    if info.get("episode"):
                        finished.append(info["episode"])
                    blowups += info["blowups"]
                    reward_sum += float(sum(finite(v).mean() for v in info["reward_terms"]["r_total"].values()))
                    _accumulate(terms, info["reward_terms"])
                completed, env_steps = iteration + 1, env_steps + steps_per_iteration * rank.world_size
                row = {**pooled_row(rank, stats, finished, completed=completed, env_steps=env_steps,
                                    wall_s=wall_before + time.perf_counter() - t0, steps=steps_per_iteration,
                                    blowups=blowups, env_time=env_time, elapsed=time.perf_counter() - began),
                       "mean_reward": rank.averaged({"r": reward_sum / config.rollouts})["r"],
                       "cpu_s": cpu_before + time.process_time() - c0}
                term_means = rank.averaged({t: {s: v / config.rollouts for s, v in sides.items()}
                                            for t, sides in terms.items()})
                if log is not None:
                    log.row(row, term_means)
                bar.update(1)
                bar.set_postfix(fps=f"{row['fps']:.0f}", env_fps=f"{row['env_fps']:.0f}", r1=f"{row['r1@0.1']:.3f}",
                                r2=f"{row['r2@0.1']:.3f}", eps=stats.episodes, refresh=False)
                saved, stopping = end_iteration(rank, config.checkpoint_interval, completed, saved, save,
                                                stop.requested)
                if stopping:
                    interrupted = True
                    break
                if _budget_spent(rank, config.cpu_budget_minutes, row["cpu_s"]):
                    break
        except KeyboardInterrupt:
            # a second signal, or an interrupt from inside a step: the agent holds the last update's weights, unless
            # it came during that update
            interrupted = True
        finally:
            close_all(bar, log, env)
    saved = final_checkpoint(rank, run_dir, completed, saved, save, interrupted)
    return TrainResult(run_dir, saved, completed, env_steps, interrupted, stats.means())


def _budget_spent(rank, budget_minutes: float | None, cpu_s: float) -> bool:
    """Whether rank 0's CPU time reached the budget; every rank gets rank 0's answer, so all stop together."""
    return budget_minutes is not None and rank.any_rank(rank.is_main and cpu_s >= 60.0 * budget_minutes)


def _accumulate(total: dict[str, dict[str, float]], terms: dict[str, dict[str, torch.Tensor]]) -> None:
    for term, sides in terms.items():
        for side, value in sides.items():
            total.setdefault(term, {}).setdefault(side, 0.0)
            total[term][side] += float(finite(value).mean())


def _seed_everything(seed: int, torch_threads: int | None) -> None:
    if torch_threads:
        torch.set_num_threads(torch_threads)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _check_same_run(config: TeacherConfig, saved: TeacherConfig) -> None:
    ours, theirs = config.to_dict(), saved.to_dict()
    different = [k for k in ours if k not in RESUMABLE_CHANGES and ours[k] != theirs.get(k)]
    if different:
        raise ValueError(f"--resume with a different configuration ({', '.join(different)}); the run's "
                         "checkpoint config is used by `bidexhd train teacher --resume`")
