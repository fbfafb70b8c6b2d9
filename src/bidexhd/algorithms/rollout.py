"""Recorded rollouts: a policy's episodes on one task, step by step, replayable without simulating again.

`record_rollout` runs `episodes` envs of the task (each its own reset noise, seeded like evaluation) until each
has finished its first episode, or for `max_steps` control steps. Frame 0 is the reset state; frame t the state
after control step t with that step's stage, r1/r2 state and reward terms. An env's frames stop before the step
that reset it (that state belongs to the next episode), so episodes differ in length: arrays are padded with their
last frame to the longest, `lengths` says how many are real.

File (`.npz`, loads with allow_pickle=False): `manifest` (JSON: FORMAT, VERSION, task id, split, group, task set
path and content hash, policy name and kind, fps, thresholds, metric keys, reward terms, episodes' r1/r2 or null
where unfinished, scene config), and arrays, E episodes × T frames:
    qpos (E, T, nq) float64 · stage2 (E, T) bool · tracking_index (E, T) int32 · lengths (E,) int32 ·
    r1 (E, T, K) bool (the hold was met at threshold k) · r2_hits (E, T, K) int32 (tracked indices hit so far) ·
    reference_pos (E, T, 2, 3) / reference_quat (E, T, 2, 4): the reference poses of (object, tool), x̂_0 in
    stage 1 and the tracked target in stage 2 · reward.<term> (E, T, 2) float32 per side (left, right).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bidexhd.algorithms.rollout_policy import RolloutPolicy
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.reward import TERM_KEYS
from bidexhd.sim.scene import SceneConfig
from bidexhd.sim.task_tensors import SIDE_OBJECT, SIDES
from bidexhd.sim.wrist_chart import identity_charts
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.cache import atomic_savez
from bidexhd.utils.manifest_npz import load_manifest_npz

FORMAT = "bidexhd-rollout"
VERSION = 1
ARRAYS = ("qpos", "stage2", "tracking_index", "lengths", "r1", "r2_hits", "reference_pos", "reference_quat")


@dataclass
class Recording:
    manifest: dict[str, Any]
    """Task, task set hash, policy, fps, metric keys, the episodes' r1/r2 (see the module docstring)."""
    arrays: dict[str, np.ndarray]
    """ARRAYS plus "reward.<term>" per reward term."""

    @property
    def episodes(self) -> int:
        return int(self.arrays["lengths"].shape[0])

    @property
    def reward_terms(self) -> list[str]:
        return list(self.manifest["reward_terms"])

    def scene_config(self) -> SceneConfig:
        fields = self.manifest["scene"]
        return SceneConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})

    def wrist_chart(self) -> np.ndarray:
        """(2, 3, 3): the wrist hinge axes the recorded env ran on (world-aligned in files recorded without)."""
        return np.asarray(self.manifest.get("wrist_chart", identity_charts()), dtype=float)

    def check_taskset(self, taskset: TaskSet, taskset_path: str | Path) -> Task:
        """The recorded task of `taskset`; a one-line error naming both files when the set is another."""
        if taskset.content_hash() != self.manifest["taskset_hash"]:
            raise ValueError(f"rollout {self.manifest.get('path', '')} was recorded on task set "
                             f"{self.manifest['taskset']} (hash {self.manifest['taskset_hash']}), not on "
                             f"{taskset_path} (hash {taskset.content_hash()})")
        return taskset.task(self.manifest["task_id"])

    def save(self, path: str | Path) -> Path:
        return atomic_savez(Path(path), manifest=np.array(json.dumps(self.manifest)), **self.arrays)

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        manifest, arrays = load_manifest_npz(path, FORMAT, VERSION, "rollout file",
                                             "record one with `bidexhd rollout`")
        missing = [key for key in ARRAYS if key not in arrays]
        if missing:
            raise ValueError(f"{path}: field '{missing[0]}' is missing")
        manifest["path"] = str(path)
        return cls(manifest, arrays)


def record_rollout(policy: RolloutPolicy, taskset_path: str | Path, task_id: str, *, episodes: int = 1,
                   max_steps: int | None = None, nthread: int | None = 1, seed: int = 0) -> Recording:
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    taskset = TaskSet.load(taskset_path)
    task = taskset.task(task_id)
    env = BimanualEnv(taskset, episodes, nthread=nthread, config=policy.env_config, tasks=[task])
    try:
        frames, lengths, metrics = _run(env, policy.make(env), task, max_steps or 2 * env.max_episode_length, seed)
        wrist_chart = env.wrist_charts[0].tolist()
    finally:
        env.close()
    arrays = {key: np.stack([f[key] for f in frames], axis=1) for key in frames[0]}
    last = lengths - 1  # padding: each episode's last real frame repeated
    for values in arrays.values():
        for e, end in enumerate(last):
            values[e, end + 1:] = values[e, end]
    arrays["lengths"] = lengths.astype(np.int32)
    manifest = {"format": FORMAT, "version": VERSION, "task_id": task.task_id, "split": task.split,
                "group": list(task.group), "taskset": str(taskset_path), "taskset_hash": taskset.content_hash(),
                "policy": policy.name, "policy_kind": policy.kind, "fps": float(env.control_hz),
                "action_mode": policy.env_config.action_mode, "thresholds": list(policy.env_config.thresholds),
                "reward_terms": sorted(k[len("reward."):] for k in arrays if k.startswith("reward.")),
                "episode_metrics": metrics, "seed": seed, "scene": asdict(policy.env_config.scene),
                "wrist_chart": wrist_chart}
    return Recording(manifest, arrays)


def _run(env: BimanualEnv, policy, task: Task, max_steps: int,
         seed: int) -> tuple[list[dict[str, np.ndarray]], np.ndarray, list[dict[str, float] | None]]:
    """(per frame the arrays' (E, ...) slices, each episode's frame count, each episode's r1/r2 or None)."""
    n = env.num_envs
    lengths = np.zeros(n, dtype=np.int64)  # 0: still running
    metrics: list[dict[str, float] | None] = [None] * n
    obs, _ = env.reset(seed=seed)
    zero_terms = {k: {s: torch.zeros(n) for s in SIDES} for k in TERM_KEYS}
    frames = [_frame(env, task, zero_terms)]
    for step in range(1, max_steps + 1):
        with torch.no_grad():
            obs, _, terminated, truncated, info = env.step(policy(obs))
        if "episode" in info:  # its rows are the ended envs in index order (as evaluation reads them)
            ended = torch.nonzero((terminated["left"] | truncated["left"]).flatten()).flatten().tolist()
            for row, env_id in enumerate(ended):
                if not lengths[env_id]:
                    lengths[env_id] = step  # this step's state is already the next episode's reset
                    metrics[env_id] = {k: float(v[row]) for k, v in info["episode"].items() if "@" in k}
        if lengths.all():
            break
        frames.append(_frame(env, task, info["reward_terms"]))
    lengths[lengths == 0] = len(frames)
    return frames, lengths, metrics


def _frame(env: BimanualEnv, task: Task, terms: dict[str, dict[str, torch.Tensor]]) -> dict[str, np.ndarray]:
    """The current state of every env, one frame of the recording's arrays."""
    stage2 = env.stages.stage2.cpu().numpy().copy()
    index = env.stages.tracking_index(task.track_length).cpu().numpy().astype(np.int32)
    demo_frame = task.reference + index * stage2  # x̂_0 in stage 1, the tracked target in stage 2
    roles = [SIDE_OBJECT[side] for side in SIDES]
    frame = {"qpos": np.asarray(env.physics.qpos, dtype=np.float64).copy(), "stage2": stage2,
             "tracking_index": index, "r1": env.metrics.r1.cpu().numpy().T.copy(),
             "r2_hits": (env.metrics.hits + env.metrics.pending).cpu().numpy().T.astype(np.int32),
             "reference_pos": np.stack([task.trajectory[f"{r}_pos"][demo_frame] for r in roles], axis=1),
             "reference_quat": np.stack([task.trajectory[f"{r}_quat"][demo_frame] for r in roles], axis=1)}
    for name, by_side in terms.items():
        frame[f"reward.{name}"] = np.stack([by_side[s].detach().cpu().float().numpy().reshape(-1) for s in SIDES],
                                           axis=1)
    return frame
