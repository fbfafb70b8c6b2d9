"""Starts from the teacher's own stage switches (training only; `EnvConfig.switch_start_share`).

Stage 2 is where the teachers fail (BENCHMARKS.md, sessions 6-8), and it is scarce: an episode spends its first
50-150 control steps on the approach, grasp and lift, and those that never switch spend all of it there. Starts from
the human reference inside stage 2 did not help, because hands posed from the human grasp do not hold the objects
(median 5-11 control steps on the path, session 7). So this pool keeps the physical states in which the training
envs themselves switched to stage 2: both objects held within ε_succ of x̂_0 for u steps by the policy's own grip, its
joint targets (the grip's force is the gap between targets and joints) and its last actions. A share of resets
restarts from one of them, drawn at random among those of the env's task, with the tracking clock at 0, so the batch
holds far more tracking steps from grasps that work. Evaluation never starts so (`without_training_aids`).
"""

from __future__ import annotations

import numpy as np


class SwitchStatePool:
    """Per task, the last `capacity` states (qpos, qvel, joint targets, previous actions) at a stage switch."""

    def __init__(self, num_tasks: int, capacity: int, nq: int, nv: int, target_width: int, action_width: int):
        self.capacity = capacity
        self.qpos = np.zeros((num_tasks, capacity, nq))
        self.qvel = np.zeros((num_tasks, capacity, nv))
        self.targets = np.zeros((num_tasks, capacity, target_width), np.float32)
        self.actions = np.zeros((num_tasks, capacity, action_width), np.float32)
        self.count = np.zeros(num_tasks, np.int64)
        """States recorded per task since training began (the ring buffer holds the last `capacity`)."""

    def record(self, tasks: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, targets: np.ndarray,
               actions: np.ndarray) -> None:
        """Store row k of every array as a state of task `tasks[k]`, over that task's oldest one once it is full."""
        for row, task in enumerate(tasks):
            slot = self.count[task] % self.capacity
            self.qpos[task, slot], self.qvel[task, slot] = qpos[row], qvel[row]
            self.targets[task, slot], self.actions[task, slot] = targets[row], actions[row]
            self.count[task] += 1

    def available(self, tasks: np.ndarray) -> np.ndarray:
        """Whether each task has a state to start from."""
        return self.count[tasks] > 0

    def draw(self, tasks: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        """(qpos, qvel, targets, actions) rows, one state drawn uniformly per task of `tasks` (each must be
        `available`)."""
        held = np.minimum(self.count[tasks], self.capacity)
        slots = np.floor(rng.random(len(tasks)) * held).astype(np.int64)
        return tuple(a[tasks, slots].copy() for a in (self.qpos, self.qvel, self.targets, self.actions))
