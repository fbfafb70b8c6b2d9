"""The BC baseline's dataset (paper §5.4): retarget each demonstration to joint trajectories, replay them in the
simulator, record the student observations and the actions that command those joints.

Per task: the hands are retargeted frame by frame (`bidexhd.sim.retarget`, mink IK against the frozen demonstration
objects); a one-env `BimanualEnv` of the task restarts with the robots at the first frame's joints and the objects at
their first demonstration pose; it holds that frame for `settle_steps` control steps, then plays frames 0 … end,
each for f control steps (the env's tracking frequency), physically: contacts push the objects or fail to, which is
where BC's data comes from. Each step records (student observation, action) for both sides; the action is the one
that makes the env's joint targets equal the retargeted joints (`actions_for_targets`, inverted from the env's own
action mapping, clipped to [-1, 1]). Recording stops early when the episode ends (an object fell, the tracked
segment finished, time-out); after the last frame the replay holds it, unrecorded, until the episode ends, and
the replay's own r1/r2 are kept: how well the replayed joints do the task in the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.retarget import RetargetConfig, Retargeter, robot_qpos
from bidexhd.sim.scene import build_scene
from bidexhd.sim.student_observations import StudentObservations
from bidexhd.sim.task_tensors import SIDES
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.cache import atomic_savez
from bidexhd.utils.progress import progress


@dataclass
class BCDataset:
    observations: Tensor
    """(S, 2, size): student observations of both sides (left, right) at each recorded step."""
    actions: Tensor
    """(S, 2, 22): the actions that commanded the replayed joints at that step."""
    task_index: Tensor
    """(S,) long: index of the step's task in `task_ids`."""
    task_ids: list[str]
    replay_metrics: dict[str, list[float]]
    """{key: per task, in `task_ids` order}: the replay's r1/r2 (its episode played to the end)."""

    def save(self, path: str | Path) -> Path:
        return atomic_savez(Path(path), observations=self.observations.numpy(), actions=self.actions.numpy(),
                            task_index=self.task_index.numpy(), task_ids=np.array(self.task_ids),
                            **{f"replay.{k}": np.array(v) for k, v in self.replay_metrics.items()})

    @classmethod
    def load(cls, path: str | Path) -> BCDataset:
        with np.load(path, allow_pickle=False) as data:
            missing = {"observations", "actions", "task_index", "task_ids"} - set(data.files)
            if missing:
                raise ValueError(f"{path}: not a BC dataset (fields {', '.join(sorted(missing))} missing)")
            return cls(torch.from_numpy(data["observations"]), torch.from_numpy(data["actions"]),
                       torch.from_numpy(data["task_index"]), [str(t) for t in data["task_ids"]],
                       {k.removeprefix("replay."): data[k].tolist() for k in data.files if k.startswith("replay.")})


def actions_for_targets(env: BimanualEnv, targets: Tensor) -> dict[str, Tensor]:
    """Actions {side: (N, 22)} whose joint targets (`env.controls`) are `targets` (N, 44), clipped to [-1, 1].

    The env's mapping from actions to targets is affine per joint (absolute ranges, the moving average, delta
    steps inside the limits), so two probes give it exactly, whatever the action mode."""
    n, size = env.num_envs, env.action_size

    def probe(value: float) -> Tensor:
        return env.controls({side: torch.full((n, size), value) for side in SIDES})[1]

    at_zero, slope = probe(0.0), probe(1.0) - probe(0.0)
    safe = torch.where(slope.abs() > 1e-9, slope, torch.ones_like(slope))
    action = torch.where(slope.abs() > 1e-9, (targets - at_zero) / safe, torch.zeros_like(slope)).clamp(-1.0, 1.0)
    return dict(zip(SIDES, action.split(size, dim=1), strict=True))


def replay_task(taskset: TaskSet, task: Task, env_config: EnvConfig, joints: dict[str, np.ndarray], k_future: int,
                num_points: int, point_noise: float, settle_steps: int, nthread: int | None,
                seed: int) -> tuple[Tensor, Tensor, dict[str, float]]:
    """(observations (T, 2, size), actions (T, 2, 22), first-episode r1/r2) of one task's physical replay."""
    env = BimanualEnv(taskset, 1, nthread=nthread, config=env_config, tasks=[task])
    try:
        env.reset(seed=seed)
        env.restart_from(np.array([0]), robot_qpos(env.scene, task, joints, 0)[None])
        observer = StudentObservations(env, k_future, num_points, point_noise, seed)
        f = int(env.task_data.tracking_frequency[0])
        frames = [0] * settle_steps + [frame for frame in range(task.end + 1) for _ in range(f)]
        observations, actions = [], []
        # past the last frame the replay holds it, unrecorded, until the episode ends: that gives its r1/r2
        for step in range(len(frames) + env.config.episode_length):
            frame = frames[min(step, len(frames) - 1)]
            target = torch.as_tensor(np.concatenate([joints[s][frame] for s in SIDES]), dtype=torch.float32)[None]
            action = actions_for_targets(env, target)
            if step < len(frames):
                observations.append(observer.observe())
                actions.append(torch.cat([action[s] for s in SIDES]))
            _, _, _, _, info = env.step(action)
            if "episode" in info:
                break
        metrics = {k: float(v[0]) for k, v in info["episode"].items() if "@" in k}
        return torch.stack(observations), torch.stack(actions), metrics
    finally:
        env.close()


def collect_bc_dataset(taskset: TaskSet, tasks: list[Task], env_config: EnvConfig, *, k_future: int,
                       num_points: int, point_noise: float = 0.002, settle_steps: int = 25,
                       retarget: RetargetConfig | None = None, nthread: int | None = None, seed: int = 0,
                       show_progress: bool = True) -> BCDataset:
    observations, actions, index, metrics = [], [], [], {}
    for i, task in enumerate(progress(tasks, "retargeting and replaying demonstrations", show_progress)):
        scene = build_scene(taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh], env_config.scene)
        joints = Retargeter(scene, retarget).retarget(task).joints
        obs, act, replay = replay_task(taskset, task, env_config, joints, k_future, num_points, point_noise,
                                       settle_steps, nthread, seed + i)
        observations.append(obs)
        actions.append(act)
        index.append(torch.full((len(obs),), i, dtype=torch.long))
        for key, value in replay.items():
            metrics.setdefault(key, []).append(value)
    return BCDataset(torch.cat(observations), torch.cat(actions), torch.cat(index), [t.task_id for t in tasks],
                     metrics)
