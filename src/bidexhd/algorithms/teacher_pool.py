"""The experts of a DAgger run: teacher run directories loaded, each labelling the envs of its sub-task group.

IPPO and MAPPO teachers act per hand (MAPPO's critic is not needed to act), centralised PPO teachers on both hands'
observations side by side; each sees exactly the observation it was trained on (`BimanualEnv` builds it), so all
teachers must share one env configuration, all but the reset-noise seed: the observation layout, the action mapping,
the episode rules and the reward switches (`use_grasp_centre` moves the grasp centre the observation points to).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from bidexhd.algorithms.agents import build_teacher
from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint, restore_modules
from bidexhd.algorithms.env_adapters import finite
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, without_training_aids
from bidexhd.tasks.fingerprint import require_same_tasks

_PRIVATE_FIELDS = ("seed",)  # the only EnvConfig field teachers may differ in


@dataclass
class TeacherRun:
    run_dir: str
    checkpoint: Path
    config: TeacherConfig
    modules: dict[str, Any]
    task_digests: dict[str, str] | None = None
    """The checkpoint's {task_id: content digest} of its Train tasks; None in checkpoints older than digests."""

    @classmethod
    def from_checkpoint(cls, run_dir: str, path: Path, payload: dict[str, Any]) -> TeacherRun:
        return cls(str(run_dir), path, TeacherConfig.from_dict(payload["config"], str(path)), payload["modules"],
                   payload.get("task_digests"))


def load_teacher_runs(run_dirs: tuple[str, ...] | list[str]) -> list[TeacherRun]:
    """Load each run's latest checkpoint (or the checkpoint file given); check they can label one env together."""
    if not run_dirs:
        raise ValueError("no teachers given: pass the teacher run directories (--teachers RUN_DIR ...)")
    runs = []
    for run_dir in run_dirs:
        path = resolve_checkpoint(run_dir)
        payload = load_checkpoint(path)
        if payload.get("policy", "teacher") != "teacher":
            raise ValueError(f"{run_dir}: field 'policy' is '{payload['policy']}', not a teacher checkpoint")
        runs.append(TeacherRun.from_checkpoint(run_dir, path, payload))
    check_compatible(runs)
    return runs


def check_compatible(runs: list[TeacherRun]) -> None:
    """One teacher per group, all trained in the same env configuration; the error names the offending run."""
    first = runs[0]
    for run in runs[1:]:
        if run.config.group == first.config.group:
            raise ValueError(f"{run.run_dir}: teaches group {run.config.group}, as {first.run_dir} does already")
        different = _observed_differences(first.config.env_config(), run.config.env_config())
        if different:
            raise ValueError(f"{run.run_dir}: env configuration differs from {first.run_dir}'s in "
                             f"{', '.join(different)}: the teachers cannot label one env")


def _observed_differences(a: EnvConfig, b: EnvConfig) -> list[str]:
    ours, theirs = dataclasses.asdict(a), dataclasses.asdict(b)
    return [k for k in ours if k not in _PRIVATE_FIELDS and ours[k] != theirs[k]]


def shared_env_config(runs: list[TeacherRun], seed: int) -> EnvConfig:
    """The env configuration the teachers trained in, without their training aids (students learn and are
    evaluated from the true initial state in the true physics), its reset noise seeded by `seed`."""
    return without_training_aids(runs[0].config.env_config(), seed=seed)


class TeacherPool:
    """Expert actions for every env of `env`: env i is labelled by the teacher of `env.tasks[i mod M]`'s group."""

    def __init__(self, runs: list[TeacherRun], env: BimanualEnv):
        by_group = {tuple(run.config.group): run for run in runs}
        env_groups = [tuple(env.tasks[i % len(env.tasks)].group) for i in range(env.num_envs)]
        missing = sorted(set(env_groups) - set(by_group))
        if missing:
            raise ValueError(f"no teacher for group(s) {missing}: pass a teacher run of each group the env runs")
        for run in runs:
            require_same_tasks(run.run_dir, run.task_digests, env.taskset, env.tasks, run.config.taskset)
        self.action_size, self.experts = env.action_size, []
        for group, run in by_group.items():
            rows = torch.tensor([i for i, g in enumerate(env_groups) if g == group], dtype=torch.long)
            if not len(rows):
                continue
            teacher = build_teacher(run.config, env, memory=False)
            restore_modules(teacher.modules, run.modules)
            teacher.agent.enable_training_mode(False, apply_to_models=True)
            self.experts.append((rows, teacher))
        self.algos = sorted({run.config.algo for run in runs})

    @torch.no_grad()
    def label(self, obs: dict[str, Tensor]) -> dict[str, Tensor]:
        """The teachers' mean actions {side: (N, 22)}, clipped to [-1, 1], for the env's teacher observations `obs`."""
        n = obs["left"].shape[0]
        actions = {side: torch.zeros(n, self.action_size) for side in obs}
        for rows, teacher in self.experts:
            left, right = finite(obs["left"][rows]), finite(obs["right"][rows])
            if teacher.multi_agent:
                state = torch.cat([left, right], dim=1) if teacher.env.shared_state else None
                _, outputs = teacher.agent.act({"left": left, "right": right}, {"left": state, "right": state},
                                               timestep=0, timesteps=0)
                chosen = teacher.env.mean_actions(outputs)
            else:
                _, outputs = teacher.agent.act(torch.cat([left, right], dim=1), None, timestep=0, timesteps=0)
                chosen = dict(zip(("left", "right"), outputs["mean_actions"].split(self.action_size, dim=1),
                                  strict=True))
            for side in actions:  # clipped as the env clips them: what the teacher commands, not its raw mean
                actions[side][rows] = chosen[side].to(actions[side].dtype).clamp(-1.0, 1.0)
        return actions
