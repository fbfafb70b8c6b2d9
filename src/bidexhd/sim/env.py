"""`BimanualEnv`: num_envs worlds of two LEAP hands, stepped in batches; torch tensors in and out.

Agents `left` (target object) and `right` (tool). Env i runs task i mod M of the tasks it is given, so
one batch mixes tasks with different meshes. One control step = `scene.substeps` physics steps through
`mujoco.rollout` threads; observations, the two-stage reward, the stage machine and the r1/r2 metrics
are vectorised tensor code. Episodes end on time-out, when the reference trajectory is finished, when
an object falls off the table, or when a world's physics blows up; such envs reset automatically, and
`info` reports finished episodes' metrics and the number of blow-ups.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.metrics import EpisodeMetrics
from bidexhd.sim.observations import observation_layout, side_observation
from bidexhd.sim.physics import BatchedPhysics
from bidexhd.sim.reward import side_reward
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.stages import StageTracker, tracking_frequency
from bidexhd.sim.task_tensors import build_task_tensors, object_identifiers
from bidexhd.sim.torch_rotations import quat_rotate
from bidexhd.tasks.taskset import Task, TaskSet

AGENTS = ("left", "right")


class BimanualEnv:
    possible_agents: ClassVar[list[str]] = list(AGENTS)

    def __init__(self, taskset: TaskSet, num_envs: int, backend: str = "cpu", nthread: int | None = None,
                 config: EnvConfig | None = None, tasks: Sequence[Task] | None = None, device: str = "cpu"):
        if backend != "cpu":
            raise NotImplementedError(f"backend '{backend}' is not available yet; use backend='cpu'")
        self.config = config or EnvConfig()
        self.tasks = list(tasks) if tasks is not None else taskset.select(split="train")
        if not self.tasks:
            raise ValueError("no tasks to run: the task set has no valid tasks for this selection")
        self.taskset, self.num_envs, self.device = taskset, num_envs, torch.device(device)
        self.agents = list(AGENTS)
        scenes = build_scenes(taskset, self.config.scene, self.tasks[:num_envs])  # only the tasks some env runs
        self.scene = scenes[0]  # index layout shared by every scene (checked by the physics batch)
        self.control_hz = 1.0 / (self.scene.model.opt.timestep * self.scene.config.substeps)
        self.physics = BatchedPhysics([scenes[i % len(scenes)].model for i in range(num_envs)],
                                      self.scene.config.substeps, nthread or os.cpu_count() or 1)
        self._initial_qpos = np.stack([scenes[i % len(scenes)].initial_qpos for i in range(num_envs)])
        frequencies = [self.config.f or tracking_frequency(self.control_hz, t.fps) for t in self.tasks]
        self.task_data = build_task_tensors(self.tasks, num_envs, frequencies,
                                            object_identifiers(taskset.tasks, self.config.max_objects), self.device)
        reward = self.config.reward
        self.stages = StageTracker(num_envs, self.config.u, self.task_data.tracking_frequency, self.device,
                                   free_steps=None if reward.use_stage1 else reward.free_steps)
        self.metrics = EpisodeMetrics(num_envs, self.config.thresholds, self.config.u, self.device)
        self._side = {s: getattr(self.scene, s) for s in AGENTS}
        self._ranges = {s: torch.as_tensor(self._side[s].ctrl_range, dtype=torch.float32) for s in AGENTS}
        self.prev_action = {s: torch.zeros(num_envs, 22, device=self.device) for s in AGENTS}
        self.targets = {s: torch.zeros(num_envs, 22) for s in AGENTS}
        self.initial_obj_pos = {s: torch.zeros(num_envs, 3, device=self.device) for s in AGENTS}
        self.episode_step = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.blowups = 0
        self._rng = np.random.default_rng(self.config.seed)
        self.layout = observation_layout(self.config.max_objects, self.config.include_targets)
        self.observation_size = sum(size for _, size in self.layout)
        self.action_size = 22

    # ---- public API -------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> tuple[dict[str, Tensor], dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._reset_envs(np.arange(self.num_envs))
        return self._observations(), {}

    def step(self, actions: dict[str, Tensor]):
        ctrl = np.zeros((self.num_envs, self.scene.model.nu))
        for side in AGENTS:
            action = actions[side].detach().to("cpu", torch.float32).clamp(-1.0, 1.0)
            self.targets[side] = self._joint_targets(side, action)
            ctrl[:, self._side[side].actuator_ids] = self.targets[side].numpy()
            self.prev_action[side] = action.to(self.device)
        blown = self.physics.step(ctrl)
        self.episode_step += 1
        quantities = self._read()
        terms = self._rewards(quantities)
        finished = self.stages.finished(self.task_data.track_length)
        fell = self._fell(quantities)
        timeout = self.episode_step >= self.config.episode_length
        blown_t = torch.as_tensor(blown, device=self.device)
        terminated = finished | fell | blown_t
        truncated = timeout & ~terminated
        done = terminated | truncated
        info = {"reward_terms": {s: {k: v.mean().item() for k, v in terms[s].items() if k.startswith("r_")}
                                 for s in AGENTS},
                "blowups": int(blown.sum())}
        self.blowups += int(blown.sum())
        if done.any():
            ids = torch.nonzero(done).flatten()
            info["episode"] = {k: v.cpu() for k, v in self.metrics.finish(ids).items()}
            info["episode"]["task_index"] = self.task_data.task_index[ids].cpu()
            self._reset_envs(ids.cpu().numpy())
        rewards = {s: terms[s]["r_total"][:, None] for s in AGENTS}
        return (self._observations(), rewards, {s: terminated[:, None] for s in AGENTS},
                {s: truncated[:, None] for s in AGENTS}, info)

    def state(self) -> Tensor:
        """Both sides' observations side by side (the centralised critic's input for MAPPO)."""
        obs = self._observations()
        return torch.cat([obs["left"], obs["right"]], dim=1)

    def close(self) -> None:
        self.physics.close()

    # ---- internals --------------------------------------------------------------------------------------
    def _joint_targets(self, side: str, action: Tensor) -> Tensor:
        low, high = self._ranges[side][:, 0], self._ranges[side][:, 1]
        if self.config.action_mode == "absolute":
            return low + 0.5 * (action + 1.0) * (high - low)
        return torch.clamp(self.targets[side] + action * self.config.delta_scale * (high - low), low, high)

    def _reset_envs(self, env_ids: np.ndarray) -> None:
        qpos = self._initial_qpos[env_ids].copy()
        noise = self.config.object_noise
        for side in AGENTS:
            adr = self._side[side].object_qpos_adr
            qpos[:, adr : adr + 2] += self._rng.uniform(-noise, noise, size=(len(env_ids), 2))
        self.physics.set_state(env_ids, qpos)
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        for side in AGENTS:
            adr = self._side[side].object_qpos_adr
            self.initial_obj_pos[side][ids] = torch.as_tensor(qpos[:, adr : adr + 3], dtype=torch.float32,
                                                              device=self.device)
            self.prev_action[side][ids] = 0.0
            self.targets[side][ids.cpu()] = torch.as_tensor(
                qpos[:, self._side[side].qpos_adr], dtype=torch.float32)
        self.episode_step[ids] = 0
        self.stages.reset(ids)
        self._cached = None

    def _read(self) -> dict[str, dict[str, Tensor]]:
        state = torch.from_numpy(self.physics.state).to(self.device, torch.float32)
        sensors = torch.from_numpy(self.physics.sensordata).to(self.device, torch.float32)
        qpos, qvel = state[:, self.physics.qpos_slice], state[:, self.physics.qvel_slice]
        slices = self.scene.sensor_slices
        out = {}
        for side in AGENTS:
            index = self._side[side]
            low, high = self._ranges[side][:, 0].to(self.device), self._ranges[side][:, 1].to(self.device)
            q = qpos[:, index.qpos_adr]
            side_data = {
                "joint_pos_scaled": 2.0 * (q - low) / (high - low) - 1.0,
                "joint_vel": qvel[:, index.dof_adr] * self.config.velocity_scale,
                "fingertips": torch.stack([sensors[:, slices[f"{side}_tip{k}_pos"]] for k in range(4)], dim=1),
            }
            for name in ("palm_pos", "palm_quat", "obj_pos", "obj_quat", "obj_linvel", "obj_angvel"):
                side_data[name] = sensors[:, slices[f"{side}_{name}"]]
            out[side] = side_data
        self._cached = out
        return out

    def _centres(self, side: str, q: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        data = self.task_data.side(side)
        grasp = q["obj_pos"] + quat_rotate(q["obj_quat"], data.grasp_centre_local)
        geometric = q["obj_pos"] + quat_rotate(q["obj_quat"], data.geometric_centre_local)
        return grasp, geometric

    def _current_reference(self, side: str) -> Tensor:
        data = self.task_data.side(side)
        index = self.stages.tracking_index(self.task_data.track_length)
        tracked = data.track_pos[torch.arange(self.num_envs, device=self.device), index]
        return torch.where(self.stages.stage2[:, None], tracked, data.reference_pos)

    def _rewards(self, quantities: dict[str, dict[str, Tensor]]) -> dict[str, dict[str, Tensor]]:
        eps = self.config.reward.eps_succ
        reference_distance = {s: torch.linalg.norm(quantities[s]["obj_pos"] - self.task_data.side(s).reference_pos,
                                                   dim=1) for s in AGENTS}
        self.stages.update((reference_distance["left"] <= eps) & (reference_distance["right"] <= eps))
        index = self.stages.tracking_index(self.task_data.track_length)
        rows = torch.arange(self.num_envs, device=self.device)
        terms, track_distance = {}, {}
        for side in AGENTS:
            q, data = quantities[side], self.task_data.side(side)
            grasp, geometric = self._centres(side, q)
            track_target = data.track_pos[rows, index]
            terms[side] = side_reward(
                self.config.reward, wrist_pos=q["palm_pos"], fingertip_pos=q["fingertips"], grasp_centre=grasp,
                object_pos=q["obj_pos"], object_quat=q["obj_quat"], reference_pos=data.reference_pos,
                reference_quat=data.reference_quat, initial_pos=self.initial_obj_pos[side], track_target=track_target,
                stage2=self.stages.stage2, geometric_centre=geometric)
            track_distance[side] = torch.linalg.norm(q["obj_pos"] - track_target, dim=1)
        self.metrics.update(reference_distance["left"], reference_distance["right"], self.stages.stage2, index,
                            track_distance["left"], track_distance["right"], self.task_data.track_length)
        return terms

    def _fell(self, quantities: dict[str, dict[str, Tensor]]) -> Tensor:
        floor = self.scene.table_height - self.config.fall_depth
        return (quantities["left"]["obj_pos"][:, 2] < floor) | (quantities["right"]["obj_pos"][:, 2] < floor)

    def _observations(self) -> dict[str, Tensor]:
        quantities = self._cached or self._read()
        obs = {}
        for side in AGENTS:
            q = quantities[side]
            onehot = torch.nn.functional.one_hot(self.task_data.side(side).identifier, self.config.max_objects)
            extra = {}
            if self.config.include_targets:
                extra = {"grasp_centre": self._centres(side, q)[0], "reference": self._current_reference(side),
                         "stage2": self.stages.stage2}
            obs[side] = side_observation(**q, obj_id_onehot=onehot.to(q["palm_pos"].dtype),
                                         prev_action=self.prev_action[side], **extra)
        return obs
