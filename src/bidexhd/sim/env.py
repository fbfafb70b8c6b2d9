"""`BimanualEnv`: num_envs worlds of two LEAP hands, stepped in batches; torch tensors in and out.

Agents `left` (target object) and `right` (tool). Env i runs task i mod M of the tasks it is given, so
one batch mixes tasks with different meshes. One control step = `scene.config.substeps` physics steps
through `mujoco.rollout`; observations, the two-stage reward, the stage machine and the r1/r2 metrics
are vectorised tensor code with both hands stacked (rows 0..N-1 left, N..2N-1 right). Episodes end on
time-out, when the reference trajectory is finished, when an object falls off the table, or when a
world's physics blows up; such envs reset automatically, and `info` reports the finished episodes'
metrics and the number of blow-ups.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import replace
from typing import ClassVar, NamedTuple

import numpy as np
import torch
from torch import Tensor

from bidexhd.errors import ArgumentError
from bidexhd.sim.control_slots import ControlSlot, control_slot
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.fused_post_step import FusedPostStep
from bidexhd.sim.fused_step import ACTION_MODES, joint_controls
from bidexhd.sim.leap_constants import HAND_DOF, WRIST_DOF
from bidexhd.sim.metrics import EpisodeMetrics
from bidexhd.sim.object_feedback import SLIDES, ObjectFeedback, slide_axes
from bidexhd.sim.object_guide import guide_wrench
from bidexhd.sim.observation_layout import (
    JOINTS,
    REFERENCE_SIZE,
    SENSOR_BLOCKS,
    SENSOR_OFFSETS,
    critic_layout,
    policy_layout,
)
from bidexhd.sim.observation_layout import size as layout_size
from bidexhd.sim.observations import quantity_views, write_observation
from bidexhd.sim.physics import BatchedPhysics
from bidexhd.sim.reference_hands import ReferenceHands, reference_hands
from bidexhd.sim.reference_tensors import (
    build_reference_tensors,
    feedforward_displacement,
    needed_steps,
    reference_joints,
    residual_scales,
)
from bidexhd.sim.reward import aim_rotation, row_reward
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.servo_lead import servo_lags
from bidexhd.sim.stages import StageTracker
from bidexhd.sim.switch_starts import SwitchStatePool
from bidexhd.sim.task_tensors import SIDES, build_task_tensors, object_identifiers
from bidexhd.sim.terminations import object_lost, off_track
from bidexhd.sim.vector_math import distances, posed_points, scaled_joint
from bidexhd.sim.wrist_chart import identity_charts, with_charts
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.config_checks import require_count

ACTION_SIZE = JOINTS


class ReadColumns(NamedTuple):
    """`BimanualEnv.read_columns`: numpy int64 columns, left hand's then the right's, and float32 joint ranges."""

    qpos: np.ndarray  # (44,) joint positions in qpos
    dof: np.ndarray  # (44,) joint velocities in qvel
    sensor: np.ndarray  # (2 × sensor size,) the SENSOR_BLOCKS values in sensordata
    low: np.ndarray  # (44,) lower end of each joint's control range
    span: np.ndarray  # (44,) its width


class BimanualEnv:
    possible_agents: ClassVar[list[str]] = list(SIDES)

    def __init__(self, taskset: TaskSet, num_envs: int, backend: str | None = None, nthread: int | None = None,
                 config: EnvConfig | None = None, tasks: Sequence[Task] | None = None, device: str = "cpu"):
        self.config = config or EnvConfig()
        require_count("BimanualEnv", "num_envs", num_envs)
        require_count("BimanualEnv", "nthread", nthread, optional=True)
        self.backend = backend or self.config.backend  # the argument wins over EnvConfig.backend
        if self.backend not in ("cpu", "warp"):
            raise ValueError(f"backend '{self.backend}' is not 'cpu' or 'warp'")
        self.tasks = list(tasks) if tasks is not None else taskset.select(split="train")
        if not self.tasks:
            raise ValueError("no tasks to run: the task set has no valid tasks for this selection")
        self.taskset, self.num_envs, self.device = taskset, num_envs, torch.device(device)
        self.agents = list(SIDES)
        if self.config.action_mode not in ACTION_MODES:
            raise ValueError(f"EnvConfig.action_mode '{self.config.action_mode}' is not one of "
                             f"{', '.join(ACTION_MODES)}")
        residual = self.config.action_mode == "residual"
        self._residual_mode, self._feedforward = residual, self.config.track_feedforward
        self._writes_reference_next = residual or self._feedforward
        needs_reference = (residual or self._feedforward or self.config.reference_start_share > 0
                           or self.config.track_start_share > 0)
        scenes = (build_scenes(taskset, self.config.scene, self.tasks[:num_envs])  # only tasks some env runs
                  if self.backend == "cpu" or needs_reference else None)
        frequencies = [self.config.tracking_frequency(t.fps) for t in self.tasks]
        references = self._references(taskset, scenes, frequencies) if needs_reference else None
        charts = ([r.wrist_chart for r in references] if references is not None
                  else [identity_charts()] * len(self.tasks[:num_envs]))
        self.wrist_charts = np.stack([charts[i % len(charts)] for i in range(num_envs)])
        """(N, 2, 3, 3): each env's wrist hinge axes per side (sim/wrist_chart.py; world-aligned without a
        reference)."""
        if self.backend == "warp":
            from bidexhd.sim.physics_warp import warp_physics  # Warp is an optional extra

            self.scene, self.physics, initial = warp_physics(taskset, self.config, self.tasks[:num_envs], num_envs,
                                                             self.device, charts)
        else:
            self.scene = scenes[0]  # every scene shares this index layout (checked when the scenes are built)
            models = [with_charts(scene.model, chart) for scene, chart in zip(scenes, charts, strict=True)]
            self.physics = BatchedPhysics([models[i % len(models)] for i in range(num_envs)],
                                          self.scene.config.substeps, nthread or os.cpu_count() or 1)
            initial = [scene.initial_qpos for scene in scenes]
        self.control_hz = 1.0 / self.scene.config.control_dt
        self._initial_qpos = np.stack([initial[i % len(initial)] for i in range(num_envs)])
        self.task_data = build_task_tensors(self.tasks, num_envs, frequencies,
                                            object_identifiers(taskset.tasks, self.config.max_objects), self.device)
        reward = self.config.reward
        self.stages = StageTracker(num_envs, self.config.u, self.task_data.tracking_frequency, self.device,
                                   free_steps=None if reward.use_stage1 else reward.free_steps)
        self.metrics = EpisodeMetrics(num_envs, self.config.thresholds, self.config.u, self.device)
        self._build_indices()
        self.episode_limit = torch.full((num_envs,), self.config.episode_length, dtype=torch.long, device=self.device)
        if self.config.approach_steps is not None and not residual:
            self._fit_episodes(self.config.approach_steps)
        self.reference, self.reference_next = None, np.zeros((num_envs, 2 * ACTION_SIZE), np.float32)
        """The reference part of the next control's joint targets: residual mode's reference joints, or with
        `track_feedforward` the wrist displacement since tracking began (zeros otherwise)."""
        self.feedforward_origin = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        """`track_feedforward`: the tracked reference row the displacement is measured from (0; j after a start
        inside stage 2 at row j)."""
        self.residual = np.zeros((num_envs, 2 * ACTION_SIZE), np.float32)
        self._residual_scale = np.zeros(2 * ACTION_SIZE, np.float32)  # read by joint_controls in residual mode only
        self._has_reference = np.zeros(num_envs, np.bool_)
        if needs_reference:
            self._build_reference(references, scenes)
        self.prev_action = torch.zeros(2 * num_envs, ACTION_SIZE, device=self.device)
        self.targets = torch.zeros(num_envs, 2 * ACTION_SIZE)
        self._control_slots = tuple(control_slot(num_envs, self.scene.model.nu) for _ in range(2))
        self._control_slot = 0  # the slot `step` wrote last
        self.initial_obj_pos = torch.zeros(2 * num_envs, 3, device=self.device)
        self.episode_step = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._reference_started = np.zeros(num_envs, np.bool_)
        """Whether an env's current episode began from a reference state (the training log leaves those out)."""
        self.blowups = 0
        self.control_steps = 0
        """Control steps this env has taken since training began (a resumed run sets it): the assist's clock."""
        self._assist_scales = (1.0, 1.0)
        self._guide = self._object_guide_data() if self.config.assist.guides_objects else None
        self._guide_faded = False
        self._feedback = self._object_feedback() if self.config.object_feedback.active else None
        self._rng = np.random.default_rng(self.config.seed)
        self._switch_pool = (SwitchStatePool(len(self.tasks), self.config.switch_start_capacity, self.scene.model.nq,
                                             self.scene.model.nv, 2 * ACTION_SIZE, 2 * ACTION_SIZE)
                             if self.config.switch_start_share > 0 else None)
        self._was_tracking = np.zeros(num_envs, np.bool_)
        self.onehot = torch.nn.functional.one_hot(self.task_data.identifier, self.config.max_objects).float()
        self.layout = policy_layout(self.config.max_objects, self.config.include_targets, residual)
        self.observation_size = layout_size(self.layout)
        self.critic_size = layout_size(critic_layout(self.config.max_objects, self.config.include_targets, residual))
        """Both sides' observations side by side: MAPPO's critic state and centralised PPO's observation."""
        self.action_size = ACTION_SIZE
        self._quantities: dict[str, Tensor] | None = None
        # CPU: the post-physics work in one compiled pass (fused_step); the torch code below is its definition
        fused = self.backend == "cpu" and self.device.type == "cpu" and self.config.fused_cpu_step
        self._fused = FusedPostStep(self) if fused else None

    def _references(self, taskset: TaskSet, scenes, frequencies: list[int]) -> list[ReferenceHands]:
        """The reference hands of every task some env runs (residual mode and reference-state starts)."""
        reference_config = self.config.reference
        if reference_config.grasp_search.enabled:  # the search replays this env's own stage switch and reset noise
            reference_config = replace(reference_config, grasp_search=replace(
                reference_config.grasp_search, eps_succ=self.config.reward.eps_succ, u=self.config.u,
                start_noise=self.config.object_noise))
        tasks = self.tasks[: self.num_envs]
        return [reference_hands(taskset, task, scene, reference_config, f=f)  # at the env's own tracking clock
                for task, scene, f in zip(tasks, scenes, frequencies[: len(tasks)], strict=True)]

    def _build_reference(self, references: list[ReferenceHands], scenes) -> None:
        """Every env's reference joints; in residual mode also its next targets and the episode limits they need."""
        tasks = self.tasks[: self.num_envs]
        initial = [np.stack([s.initial_qpos[getattr(s, side).qpos_adr] for side in SIDES]) for s in scenes]
        lead = (servo_lags(self.scene), self.scene.config.control_dt, self.config.reference.servo_lead)
        self.reference = build_reference_tensors(references, initial, self.num_envs, self.device, lead)
        for task_id, reason in self.reference.missing.items():
            print(f"warning: task {task_id} has no reference hand trajectory ({reason}); its reference holds the "
                  "initial pose" + ("" if self._residual_mode else " and it never starts from a reference state"))
        self._has_reference = np.array([tasks[i % len(tasks)].task_id not in self.reference.missing
                                        for i in range(self.num_envs)])
        if self._residual_mode:
            self._fit_episodes(self.reference.stage1_length)
            self._residual_scale = residual_scales(self.config.residual_scale, self.scene.config.embodiment)
        if self._writes_reference_next:
            self._update_reference_next()

    def _fit_episodes(self, stage1_steps: Tensor | int) -> None:
        """Raise the envs' time-outs where their task needs more (no tracked segment is cut by the time-out)."""
        needed = needed_steps(stage1_steps, self.task_data.tracking_frequency, self.task_data.track_length,
                              self.config.u) + self.config.episode_margin
        self.episode_limit = torch.maximum(self.episode_limit, needed.to(self.device))

    @property
    def max_episode_length(self) -> int:
        """The longest episode any env can run (its time-out)."""
        return int(self.episode_limit.max())

    def _update_reference_next(self) -> None:
        """Torch path of `reference_next`: residual mode's reference for the next control step, or the feedforward
        displacement (reference_tensors.feedforward_displacement)."""
        st = self.stages
        if self._residual_mode:
            rows = reference_joints(self.reference, st.step, st.reach_step, st.stage2, ahead=1)
        else:
            rows = feedforward_displacement(self.reference, st.step, st.reach_step, st.stage2,
                                            self.feedforward_origin)
        rows = rows.cpu().numpy()
        self.reference_next[:] = np.concatenate([rows[: self.num_envs], rows[self.num_envs :]], axis=1)

    def _build_indices(self) -> None:
        """Gather indices that read both sides' joints and sensors in one indexing operation each."""
        sides = [getattr(self.scene, s) for s in SIDES]
        as_long = lambda values: torch.as_tensor(np.asarray(values), dtype=torch.long, device=self.device)  # noqa: E731
        self._qpos_index = as_long(np.concatenate([s.qpos_adr for s in sides]))
        self._dof_index = as_long(np.concatenate([s.dof_adr for s in sides]))
        slices = self.scene.sensor_slices
        self._sensor_index = as_long([i for side in SIDES for name, _ in SENSOR_BLOCKS
                                      for i in range(slices[f"{side}_{name}"].start, slices[f"{side}_{name}"].stop)])
        self._actuators = np.concatenate([s.actuator_ids for s in sides])
        ranges = torch.as_tensor(np.concatenate([s.ctrl_range for s in sides]), dtype=torch.float32)
        self._low, self._high = ranges[:, 0], ranges[:, 1]
        side_smoothing = [self.config.wrist_smoothing] * WRIST_DOF + [self.config.hand_smoothing] * HAND_DOF
        self._smoothing_np = np.array(side_smoothing * 2, dtype=np.float32)
        self._low_np, self._span_np = self._low.numpy(), (self._high - self._low).numpy()
        self._low_rows = self._stack(self._low.expand(self.num_envs, -1).to(self.device))
        self._span_rows = self._stack((self._high - self._low).expand(self.num_envs, -1).to(self.device))
        self._object_qpos = [s.object_qpos_adr for s in sides]
        self._rows = torch.arange(2 * self.num_envs, device=self.device)
        self._workspace_centre = torch.tensor([0.0, self.scene.config.object_distance], device=self.device)

    # ---- public API -------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> tuple[dict[str, Tensor], dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._reset_envs(np.arange(self.num_envs))
        return self._observations(), {}

    def controls(self, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor, np.ndarray]:
        """(clipped actions (N, 44), joint targets (N, 44), MuJoCo ctrl (N, nu)); no side effects."""
        out = control_slot(self.num_envs, self.scene.model.nu)
        self._joint_controls(actions, out, self.residual.copy())
        return out.action_tensor, out.targets_tensor, out.ctrl

    def _joint_controls(self, actions: dict[str, Tensor], out: ControlSlot, residual: np.ndarray) -> None:
        """Write the controls of `actions` into `out`, from the current targets; `residual` (N, 44) is updated in
        place (residual mode's offsets)."""
        left, right = (actions[s].detach().to("cpu", torch.float32).numpy() for s in SIDES)
        if self._feedback is not None:
            left, right = (self._feedback.add_to(s, a) for s, a in zip(SIDES, (left, right), strict=True))
        joint_controls(left, right, self.targets.numpy(), self._low_np, self._span_np, self._smoothing_np,
                       ACTION_MODES[self.config.action_mode], np.float32(self.config.delta_scale),
                       self._residual_scale, self.reference_next, residual, self._actuators, out.action,
                       out.targets, out.ctrl, out.stacked)

    def step(self, actions: dict[str, Tensor]):
        """One control step for every env: (observations, rewards, terminated, truncated by side, info).
        On the fused CPU path the returned tensors are views of buffers that the step after next (or a reset)
        overwrites, as Isaac Gym's are: they stay valid through the next step; clone what is kept longer."""
        self._control_slot ^= 1  # the other slot: the targets are written from the current ones
        out = self._control_slots[self._control_slot]
        self._joint_controls(actions, out, self.residual)
        self.targets, self.prev_action = out.targets_tensor, out.stacked_tensor.to(self.device)
        self._apply_assist()
        if self._guide is not None:
            self._guide_objects()
        blown = self.physics.step(out.ctrl)  # numpy (cpu) or a device tensor (warp)
        terms, terminated, truncated, any_done = self._post_step(blown)
        if self._switch_pool is not None:
            self._record_switches()
        info = {"reward_terms": terms, "blowups": int(blown.sum())}
        self.blowups += info["blowups"]
        if any_done:
            ids = torch.nonzero((terminated | truncated)[:, 0]).flatten()
            info["episode"] = {k: v.cpu() for k, v in self.metrics.finish(ids).items()}
            info["episode"]["task_index"] = self.task_data.task_index[ids].cpu()
            info["episode"]["reference_start"] = torch.from_numpy(self._reference_started[ids.cpu().numpy()])
            self._reset_envs(ids.cpu().numpy())
        rewards = {s: terms["r_total"][s][:, None] for s in SIDES}
        observations = self._observations()
        if self._feedback is not None:
            self._update_feedback()
        return (observations, rewards, dict.fromkeys(SIDES, terminated), dict.fromkeys(SIDES, truncated),
                info)

    @property
    def assist_scales(self) -> tuple[float, float]:
        """(gravity, friction) scales the physics ran at in the last step (1, 1: the true physics)."""
        return self._assist_scales

    def _apply_assist(self) -> None:
        scales = self.config.assist.scales(self.control_steps)
        self.control_steps += 1
        if scales != self._assist_scales:
            self.physics.scale_physics(*scales)
            self._assist_scales = scales

    def _record_switches(self) -> None:
        """Keep the state of every env that switched to stage 2 in this step (sim/switch_starts.py)."""
        tracking = self.stages.stage2.cpu().numpy().copy()
        switched = np.flatnonzero(tracking & ~self._was_tracking)
        self._was_tracking = tracking
        if switched.size:
            rows = torch.as_tensor(switched, device=self.device)
            actions = torch.cat([self.prev_action[rows], self.prev_action[rows + self.num_envs]], dim=1)
            self._switch_pool.record(self.task_data.task_index[rows].cpu().numpy(),
                                     *(np.asarray(torch.as_tensor(x)[rows].cpu()) for x in (self.physics.qpos,
                                                                                           self.physics.qvel)),
                                     self.targets[rows.cpu()].numpy(), actions.cpu().numpy())

    def _object_feedback(self) -> ObjectFeedback:
        if not self._residual_mode:
            raise ArgumentError("EnvConfig", "object_feedback", "corrects the replayed reference: it needs "
                                "action_mode='residual'")
        slides = {side: getattr(self.scene, side).qpos_adr[:SLIDES] for side in SIDES}
        axes = slide_axes(self.scene.model, self._initial_qpos[0], slides)
        return ObjectFeedback(self.config.object_feedback, self.num_envs, axes, float(self.config.residual_scale[0]),
                              self.device)

    def _update_feedback(self) -> None:
        pos, data = self.quantities()["obj_pos"], self.task_data
        index = _both_sides(self.stages.tracking_index(data.track_length))
        self._feedback.update(pos, self.initial_obj_pos, data.reference_pos, data.track_pos[self._rows, index],
                              self._stage2_rows())

    def _object_guide_data(self) -> dict[str, Tensor]:
        """What the object controller needs per stacked row (2N): mass, inertia tensor (body frame), gravity, and
        per side the objects' free-joint columns in qpos (7) and qvel (6)."""
        sides = [getattr(self.scene, s) for s in SIDES]
        masses, moments = zip(*(self.physics.body_inertia(s.object_body_id) for s in sides), strict=True)
        as_float = lambda x: torch.as_tensor(np.concatenate(x), dtype=torch.float32, device=self.device)  # noqa: E731
        columns = lambda adr, size: torch.arange(adr, adr + size, device=self.device)  # noqa: E731
        return {"mass": as_float(masses), "inertia": as_float(moments),
                "gravity": torch.as_tensor(self.scene.model.opt.gravity, dtype=torch.float32, device=self.device),
                "qpos": [columns(s.object_qpos_adr, 7) for s in sides],
                "dof": [columns(s.object_dof_adr, 6) for s in sides]}

    def _guide_objects(self) -> None:
        """The virtual object controller (sim/object_guide.py): pull each tracking env's objects to their target of
        the next control step; writes zero forces once when it has faded, then stops."""
        scale = self.guide_scale
        if scale <= 0 and self._guide_faded:
            return
        self._guide_faded = scale <= 0
        guide, data, st = self._guide, self.task_data, self.stages
        qpos, qvel = (torch.as_tensor(x).to(self.device, torch.float32) for x in (self.physics.qpos, self.physics.qvel))
        pose = torch.cat([qpos[:, c] for c in guide["qpos"]])  # (2N, 7): left rows, right rows
        twist = torch.cat([qvel[:, c] for c in guide["dof"]])
        index = _both_sides(st.tracking_index(data.track_length, ahead=1))  # after this step
        target = data.track_pos[self._rows, index]
        target_velocity = ((target - data.track_pos[self._rows, (index - 1).clamp_min(0)])
                           / (_both_sides(st.f)[:, None] * self.scene.config.control_dt))
        wrench = guide_wrench(pos=pose[:, :3], quat=pose[:, 3:], linear_velocity=twist[:, :3],
                              angular_velocity=twist[:, 3:], target_pos=target,
                              target_quat=data.track_quat[self._rows, index], target_velocity=target_velocity,
                              mass=guide["mass"], inertia=guide["inertia"],
                              gravity=guide["gravity"] * self._assist_scales[0],
                              scale=scale * self._stage2_rows().float(),
                              stiffness=self.config.assist.object_stiffness, damping=self.config.assist.object_damping)
        qfrc = torch.zeros_like(qvel)
        for side, dof in enumerate(guide["dof"]):
            qfrc[:, dof] = wrench[side * self.num_envs : (side + 1) * self.num_envs]
        self.physics.apply_forces(qfrc if self.backend == "warp" else qfrc.cpu().numpy())

    @property
    def guide_scale(self) -> float:
        """The object controller's strength in the last control step (0: off or faded)."""
        return self.config.assist.object_scale(self.control_steps - 1) if self._guide is not None else 0.0

    @property
    def workspace_centre(self) -> tuple[float, float]:
        """(x, y) of the workspace centre, from which an object's distance ends an episode (`max_object_distance`)."""
        return tuple(self._workspace_centre.tolist())

    def read_columns(self) -> ReadColumns:
        """Where both sides' joints and sensors are in the physics' qpos, qvel and sensordata, and the joint ranges
        (the fused CPU step reads the state with them)."""
        return ReadColumns(qpos=self._qpos_index.cpu().numpy(), dof=self._dof_index.cpu().numpy(),
                           sensor=self._sensor_index.cpu().numpy(), low=self._low_np, span=self._span_np)

    def state(self) -> Tensor:
        """Both sides' observations side by side (the centralised critic's input for MAPPO)."""
        obs = self._observations()
        return torch.cat([obs["left"], obs["right"]], dim=1)

    def quantities(self) -> dict[str, Tensor]:
        """The current step's joint and sensor quantities, stacked (2N, ·): what the observations are built from
        (the student's observation is computed from the same dict)."""
        if self._fused is not None:
            return self._fused.quantities()
        return self._quantities or self._read()

    def close(self) -> None:
        self.physics.close()

    # ---- internals --------------------------------------------------------------------------------------
    def _stack(self, per_env: Tensor) -> Tensor:
        """(N, 2k) with left then right columns -> (2N, k) stacked rows."""
        return torch.cat(per_env.chunk(2, dim=1), dim=0)

    def _split(self, stacked: Tensor) -> dict[str, Tensor]:
        return dict(zip(SIDES, stacked.chunk(2, dim=0), strict=True))

    def _reset_envs(self, env_ids: np.ndarray) -> None:
        qpos = self._initial_qpos[env_ids].copy()
        for adr in self._object_qpos:
            qpos[:, adr : adr + 2] += self._rng.uniform(-self.config.object_noise, self.config.object_noise,
                                                        size=(len(env_ids), 2))
        frames = np.zeros(len(env_ids), dtype=np.int64)
        track_rows = np.full(len(env_ids), -1, dtype=np.int64)
        c = self.config
        share1, share2 = (c.reference_start_share, c.track_start_share) if self.reference is not None else (0, 0)
        switched = np.zeros(len(env_ids), np.bool_)
        if share1 + share2 + c.switch_start_share > 0:  # no draw without them: the reset noise stays as it was
            draw = self._rng.random(len(env_ids))
            first = draw < share1
            if first.any():
                frames[first] = np.floor(self._rng.random(int(first.sum()))
                                         * self.reference.start_frames[env_ids[first]]).astype(np.int64)
            second = ~first & (draw < share1 + share2) & self._has_reference[env_ids]
            if second.any():
                track_rows[second] = self._pose_on_track(env_ids[second], qpos, np.flatnonzero(second))
            posed = np.flatnonzero(frames)
            if posed.size:  # hands at their reference frame (left rows env, right rows env + N), objects untouched
                self._pose_hands(qpos, posed, self.reference.stage1_pose, env_ids[posed], frames[posed])
            if self._switch_pool is not None:
                tasks = self.task_data.task_index[torch.as_tensor(env_ids, device=self.device)].cpu().numpy()
                switched = ((draw >= share1 + share2) & (draw < share1 + share2 + c.switch_start_share)
                            & self._switch_pool.available(tasks))
        if not switched.any():
            self._restart(env_ids, qpos, frames, track_rows)
            return
        state = self._switch_pool.draw(tasks[switched], self._rng)
        qpos[switched] = state[0]
        qvel = np.zeros((len(env_ids), self.scene.model.nv))
        qvel[switched] = state[1]
        track_rows[switched] = 0
        self._restart(env_ids, qpos, frames, track_rows, qvel)
        ids = torch.as_tensor(env_ids[switched], device=self.device)
        self.targets[ids.cpu()] = torch.from_numpy(state[2])  # the grip: targets past the joints, as when it switched
        actions = torch.as_tensor(state[3], device=self.device)
        self.prev_action[ids], self.prev_action[ids + self.num_envs] = actions.chunk(2, dim=1)

    def _pose_hands(self, qpos: np.ndarray, at: np.ndarray, reference: Tensor, envs: np.ndarray,
                    rows: np.ndarray) -> None:
        """qpos[at]'s hand joints from row `rows` of the reference (stage1 or track) of `envs`."""
        envs_t, rows_t = (torch.as_tensor(a, device=self.device) for a in (envs, rows))
        joints = torch.cat([reference[envs_t, rows_t], reference[envs_t + self.num_envs, rows_t]], dim=1)
        qpos[np.ix_(at, self._qpos_index.cpu().numpy())] = joints.cpu().numpy()

    def _pose_on_track(self, envs: np.ndarray, qpos: np.ndarray, at: np.ndarray) -> np.ndarray:
        """Reference-state starts inside stage 2: pick a control step j of each env's tracked segment, pose qpos[at]'s
        hands from the reference's tracked row j and both objects at the demonstration's pose of index ⌈j / f⌉;
        returns j."""
        data = self.task_data
        length, f = data.track_length.cpu().numpy()[envs], data.tracking_frequency.cpu().numpy()[envs]
        steps = np.maximum((length - 1) * f, 1)
        j = np.floor(self._rng.random(len(envs)) * steps).astype(np.int64)
        rows = np.minimum(j, self.reference.track_length.cpu().numpy()[envs] - 1)
        self._pose_hands(qpos, at, self.reference.track_pose, envs, rows)
        index = torch.as_tensor(np.minimum(-(-j // f), length - 1), device=self.device)
        for side, adr in enumerate(self._object_qpos):  # gathered on the device: only these rows come back
            stacked = torch.as_tensor(envs + side * self.num_envs, device=self.device)
            qpos[at, adr : adr + 3] = data.track_pos[stacked, index].cpu().numpy()
            qpos[at, adr + 3 : adr + 7] = data.track_quat[stacked, index].cpu().numpy()
        return j

    def restart_from(self, env_ids: np.ndarray, qpos: np.ndarray) -> dict[str, Tensor]:
        """Restart envs from full MuJoCo qpos rows instead of the scene's start (a replayed demonstration's first
        frame: the BC baseline); returns every env's observations."""
        self._restart(np.asarray(env_ids), np.asarray(qpos, dtype=np.float64))
        return self._observations()

    def _restart(self, env_ids: np.ndarray, qpos: np.ndarray, frames: np.ndarray | None = None,
                 track_rows: np.ndarray | None = None, qvel: np.ndarray | None = None) -> None:
        """Restart envs from qpos rows; `frames` (reference-state starts) sets their stage-1 clock and episode
        step to that reference frame, so the reference plays on from it; `track_rows` ≥ 0 (starts inside stage 2)
        puts an env in stage 2 that many control steps after its switch; `qvel` sets velocities (default zero)."""
        self.physics.set_state(env_ids, qpos, qvel)
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        rows = torch.cat([ids, ids + self.num_envs])
        self.initial_obj_pos[rows] = torch.as_tensor(
            np.concatenate([qpos[:, adr : adr + 3] for adr in self._object_qpos]), dtype=torch.float32,
            device=self.device)
        self.prev_action[rows] = 0.0
        self.targets[ids.cpu()] = torch.as_tensor(qpos[:, self._qpos_index.cpu().numpy()], dtype=torch.float32)
        self.stages.reset(ids)
        self.feedforward_origin[ids] = 0
        self.metrics.reset(ids)  # no-op after `finish`; restart_from and reset need it
        self.residual[env_ids] = 0.0
        if self._feedback is not None:
            self._feedback.reset(ids)
        if frames is not None and frames.any():
            start = torch.as_tensor(frames, dtype=torch.long, device=self.device)
            self.stages.step[ids] = start  # in place: the fused kernel holds views of these tensors
            self.episode_step[ids] = start
        else:
            self.episode_step[ids] = 0
        tracked = np.zeros(len(env_ids), np.bool_) if track_rows is None else track_rows >= 0
        if tracked.any():
            self._start_tracking(env_ids[tracked], track_rows[tracked])
        self._reference_started[env_ids] = tracked | (frames > 0 if frames is not None else False)
        self._was_tracking[env_ids] = tracked  # a start inside stage 2 is no switch of the env's own
        self._quantities = None
        if self._fused is not None:
            self._fused.invalidate()  # its next run writes the reference targets too
        elif self._writes_reference_next:
            self._update_reference_next()

    def _start_tracking(self, env_ids: np.ndarray, rows: np.ndarray) -> None:
        """Put envs in stage 2, `rows` control steps after a switch at step 0; their lift and approach terms keep
        measuring from the task's true start pose, not from the posed one."""
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        st = self.stages  # in place: the fused kernel holds views of these tensors
        st.step[ids] = torch.as_tensor(rows, dtype=torch.long, device=self.device)
        st.reach_step[ids] = 0
        st.consecutive[ids] = self.config.u
        st.stage2[ids] = True
        self.feedforward_origin[ids] = st.step[ids]  # in place, like the stages: the kernel views it
        start = self._initial_qpos[env_ids]
        self.initial_obj_pos[torch.cat([ids, ids + self.num_envs])] = torch.as_tensor(
            np.concatenate([start[:, adr : adr + 3] for adr in self._object_qpos]), dtype=torch.float32,
            device=self.device)

    def _read(self) -> dict[str, Tensor]:
        """Both sides' joint and sensor quantities as stacked (2N, ·) tensors."""
        # numpy views (cpu) or torch views of the device arrays (warp): as_tensor copies neither
        qpos, qvel, sensors = (torch.as_tensor(x).to(self.device, torch.float32)
                               for x in (self.physics.qpos, self.physics.qvel, self.physics.sensordata))
        values = self._stack(sensors[:, self._sensor_index])
        grasp_local = (self.task_data.grasp_centre_local if self.config.reward.use_grasp_centre
                       else self.task_data.geometric_centre_local)
        pos = values[:, SENSOR_OFFSETS["obj_pos"] : SENSOR_OFFSETS["obj_pos"] + 3]
        quat = values[:, SENSOR_OFFSETS["obj_quat"] : SENSOR_OFFSETS["obj_quat"] + 4]
        self._quantities = quantity_views(torch.cat(
            (scaled_joint(self._stack(qpos[:, self._qpos_index]), self._low_rows, self._span_rows),
             self._stack(qvel[:, self._dof_index]) * self.config.velocity_scale, values,
             posed_points(pos, quat, grasp_local)), dim=1))
        return self._quantities

    def _post_step(self, blown: np.ndarray | Tensor) -> tuple[dict[str, dict[str, Tensor]], Tensor, Tensor, bool]:
        """After the physics: advance the episode clock, stages and metrics, score the reward; (reward terms by
        side, terminated (N, 1), truncated (N, 1), whether any episode ends)."""
        if self._fused is not None:
            return self._fused.run(advance=True, blown=blown)
        self.episode_step += 1
        terms = self._rewards(self._read())
        terminated = (self.stages.finished(self.task_data.track_length) | self._fell() | self._off_track()
                      | torch.as_tensor(blown, device=self.device))
        truncated = (self.episode_step >= self.episode_limit) & ~terminated
        by_side = {k: self._split(v) for k, v in terms.items() if k.startswith("r_")}
        if self._writes_reference_next:
            self._update_reference_next()
        return by_side, terminated[:, None], truncated[:, None], bool((terminated | truncated).any())

    def _stage2_rows(self) -> Tensor:
        return _both_sides(self.stages.stage2)

    def _rewards(self, q: dict[str, Tensor]) -> dict[str, Tensor]:
        data, n = self.task_data, self.num_envs
        reference_distance = distances(q["obj_pos"], data.reference_pos)
        within = reference_distance <= self.config.reward.eps_succ
        self.stages.update(within[:n] & within[n:])
        index = _both_sides(self.stages.tracking_index(data.track_length))
        track_target = data.track_pos[self._rows, index]
        stage2 = self._stage2_rows()
        aim = aim_rotation(self.config.reward, stage2, data.reference_quat, data.track_quat[self._rows, index])
        terms = row_reward(self.config.reward, q["matrix"], reference_pos=data.reference_pos,
                           initial_pos=self.initial_obj_pos, track_target=track_target, aim_quat=aim, stage2=stage2,
                           action=self.prev_action)
        # every threshold on its own stage clock (metrics.py), not the env's
        self.metrics.update(reference_distance[:n], reference_distance[n:], q["obj_pos"], data.track_pos,
                            data.track_length, data.tracking_frequency)
        return terms

    def _off_track(self) -> Tensor:
        """(N,) bool: tracking, and an object is farther than `track_termination` from its target (0: never)."""
        limit = self.config.track_termination
        if limit <= 0:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        index = _both_sides(self.stages.tracking_index(self.task_data.track_length))
        target = self.task_data.track_pos[self._rows, index]
        far = off_track(distances(self._quantities["obj_pos"], target), limit, self._stage2_rows())
        return far[: self.num_envs] | far[self.num_envs :]

    def _fell(self) -> Tensor:
        """(N,) bool: an object of the env is lost (terminations.object_lost)."""
        pos, c = self._quantities["obj_pos"], self.config
        lost = object_lost(pos[:, 0], pos[:, 1], pos[:, 2], self.scene.table_height, c.fall_depth,
                           c.max_object_distance, *self.workspace_centre)
        return lost[: self.num_envs] | lost[self.num_envs :]

    def _observations(self) -> dict[str, Tensor]:
        if self._fused is not None:
            return self._fused.current_observations()
        q = self._quantities or self._read()
        obs = torch.empty((2 * self.num_envs, self.observation_size), device=self.device)
        index = _both_sides(self.stages.tracking_index(self.task_data.track_length))
        stage2 = self._stage2_rows()
        aim = torch.where(stage2[:, None], self.task_data.track_pos[self._rows, index], self.task_data.reference_pos)
        write_observation(obs, slice(None), q["matrix"], self.onehot, self.prev_action, aim, stage2,
                          self.config.include_targets)
        if self._residual_mode:
            st = self.stages
            obs[:, -REFERENCE_SIZE:] = torch.cat(
                [scaled_joint(reference_joints(self.reference, st.step, st.reach_step, st.stage2, ahead),
                              self._low_rows, self._span_rows) for ahead in (0, 1)], dim=1)
        return self._split(obs)


def _both_sides(per_env: Tensor) -> Tensor:
    """(N,) -> (2N,) the same value for both hands' rows (cat: several times faster than repeat on small tensors)."""
    return torch.cat((per_env, per_env))
