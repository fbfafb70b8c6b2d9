"""`WarpPhysics`: every world of a batch on one MuJoCo Warp model, state shared with torch without copies.

The model is `scene_batched`'s: one device model whose per-world fields (meshes, masses, inertias, start
poses) hold one row per task, world w using row w mod rows. `qpos`, `qvel`, `ctrl` and `sensordata` are torch
views of the Warp arrays (`wp.to_torch`: same memory, on the env's device), so the env reads observations and
writes controls without a host round trip. One control step runs `substeps` `mujoco_warp.step` calls, captured
once as a Warp graph and replayed (a CUDA graph on a GPU). Contacts and constraint rows live in fixed buffers
sized from the scene (`buffer_sizes`); filling one raises `WarpBufferOverflow` instead of dropping contacts.

As in `physics.BatchedPhysics`, `sensordata` after a step is what MuJoCo computed inside the last substep,
before integrating it; a reset refreshes the reset worlds' sensors with a forward pass.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Sequence

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp
from torch import Tensor

from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.physics import inertia_in_body_frame
from bidexhd.sim.scene import Scene
from bidexhd.sim.scene_batched import ROLES, BatchedScene, build_batched_scene
from bidexhd.sim.warp_config import WarpConfig
from bidexhd.sim.wrist_chart import with_charts
from bidexhd.tasks.taskset import Task, TaskSet

BUFFER_OVERFLOWS = {mjw.OverflowType.NEFC: "constraint rows (njmax)", mjw.OverflowType.NJMAX_NNZ: "njmax_nnz",
                    mjw.OverflowType.BROADPHASE: "contact pairs (nconmax)",
                    mjw.OverflowType.NARROWPHASE: "contacts (nconmax)", mjw.OverflowType.CCD: "CCD contacts"}


class WarpBufferOverflow(RuntimeError):
    """A world needed more contacts or constraint rows than MuJoCo Warp's fixed buffers hold."""


def buffer_sizes(batched: BatchedScene, config: WarpConfig) -> tuple[int, int]:
    """(nconmax, njmax) per world from the scene, unless set in `config`.

    Every robot body with colliders, and every convex piece present in a world, is counted as touching one
    other geom with `contacts_per_pair` contacts (a hand closed round an object, pieces on the table);
    the most pieces any row has are counted. Constraint rows: `condim` per contact (elliptic cones;
    2 (condim - 1) pyramidal) plus one per limited joint and equality.
    """
    model = batched.scene.model
    colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    on_objects = np.isin(model.geom_bodyid, [model.body(role).id for role in ROLES])
    robot = colliding & (model.geom_bodyid != 0) & ~on_objects
    pieces = int((colliding & on_objects & ~batched.absent_geoms).sum(1).max())
    touching = len(set(model.geom_bodyid[robot])) + pieces
    nconmax = config.nconmax or 8 * math.ceil(config.contacts_per_pair * touching / 8)
    rows_per_contact = int(model.geom_condim[colliding].max())
    if model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL:
        rows_per_contact = max(1, 2 * (rows_per_contact - 1))
    njmax = config.njmax or nconmax * rows_per_contact + int(model.jnt_limited.sum()) + model.neq
    return nconmax, njmax


def per_world_model(batched: BatchedScene) -> mjw.Model:
    """Row 0's device model with every `*` field that differs between rows given one row per task."""
    unique = list({id(m): m for m in batched.row_models}.values())
    row_of = {id(m): i for i, m in enumerate(unique)}
    rows = [mjw.put_model(m) for m in unique]
    values = {}
    for field in dataclasses.fields(mjw.Model):
        shape = getattr(field.type, "shape", ())
        if not shape or shape[0] != "*" or getattr(rows[0], field.name, None) is None:
            continue
        arrays = [getattr(r, field.name).numpy() for r in rows]
        if field.name == "geom_dataid" or any(not np.array_equal(a, arrays[0]) for a in arrays[1:]):
            values[field.name] = np.concatenate([arrays[row_of[id(m)]] for m in batched.row_models])
    values["geom_dataid"][batched.absent_geoms] = -1  # a mesh geom with dataid -1 is absent from that world
    model = mjw.put_model(batched.scene.model, batch_sizes={name: len(batched.row_models) for name in values})
    for name, value in values.items():
        getattr(model, name).assign(value)
    return model


class WarpPhysics:
    """`num_envs` worlds stepped `substeps` physics steps per control step on the torch device `device`."""

    def __init__(self, batched: BatchedScene, num_envs: int, substeps: int, device: str | torch.device = "cpu",
                 config: WarpConfig | None = None, max_qvel: float = 1e3):
        config = config or WarpConfig()
        wp.config.log_level = wp.LOG_WARNING  # its per-module load lines go to stdout, into `--json` output
        wp.init()
        self.torch_device = torch.device(device)
        if self.torch_device.type == "cuda" and self.torch_device.index is None:  # Warp needs the index
            self.torch_device = torch.device("cuda", torch.cuda.current_device())
        self.device = wp.device_from_torch(self.torch_device)
        self.num_envs, self.substeps, self.max_qvel = num_envs, substeps, max_qvel
        mjm = batched.scene.model
        self.nconmax, self.njmax = buffer_sizes(batched, config)
        with wp.ScopedDevice(self.device):
            self.model = per_world_model(batched)
            self.model.opt.warn_overflow = 0  # reported below as WarpBufferOverflow, not printed per kernel
            self._base_physics = (self.model.opt.gravity.numpy().copy(), self.model.geom_friction.numpy().copy())
            self.data = mjw.put_data(mjm, mujoco.MjData(mjm), nworld=num_envs, nconmax=self.nconmax, njmax=self.njmax)
        self.qpos, self.qvel = wp.to_torch(self.data.qpos), wp.to_torch(self.data.qvel)
        self.ctrl, self.sensordata = wp.to_torch(self.data.ctrl), wp.to_torch(self.data.sensordata)
        self.qfrc_applied = wp.to_torch(self.data.qfrc_applied)
        self.time, self._overflow = wp.to_torch(self.data.time), wp.to_torch(self.data.overflow)
        self._graph = None
        print("MuJoCo Warp: loading kernels (compiled on first use: minutes, then cached)", file=sys.stderr)
        self._substeps()  # compiles the kernels (a graph capture may not), then starts every world afresh
        self._reset(torch.ones(num_envs, dtype=torch.bool, device=self.torch_device))
        if config.graph:
            with wp.ScopedDevice(self.device), wp.ScopedCapture() as capture:
                self._substeps()
            self._graph = capture.graph

    nthread = 1
    """One host thread drives the device (kept for the CPU backend's interface)."""

    def _substeps(self) -> None:
        with wp.ScopedDevice(self.device):
            for _ in range(self.substeps):
                mjw.step(self.model, self.data)

    def _sync(self) -> None:
        """Order Warp's stream and torch's: each touches the other's memory right after."""
        if self.device.is_cuda:
            torch.cuda.current_stream(self.torch_device).synchronize()
            wp.synchronize_device(self.device)

    def step(self, ctrl: np.ndarray | Tensor) -> Tensor:
        """Advance every world; return a bool mask (on the device) of worlds whose physics blew up."""
        self.ctrl.copy_(torch.as_tensor(ctrl, dtype=self.ctrl.dtype, device=self.torch_device))
        self._sync()
        if self._graph is not None:
            with wp.ScopedDevice(self.device):
                wp.capture_launch(self._graph)
        else:
            self._substeps()
        self._sync()
        self._check_overflow()
        finite = torch.isfinite(self.qpos).all(1) & torch.isfinite(self.qvel).all(1)
        finite &= torch.isfinite(self.sensordata).all(1)
        too_fast = torch.nan_to_num(self.qvel, nan=torch.inf).abs().amax(1) > self.max_qvel
        return ~finite | too_fast

    def _check_overflow(self) -> None:
        flags = self._overflow & int(sum(BUFFER_OVERFLOWS))
        if bool(flags.any()):
            world = int(torch.nonzero(flags)[0])
            names = [text for bit, text in BUFFER_OVERFLOWS.items() if int(flags[world]) & int(bit)]
            raise WarpBufferOverflow(
                f"MuJoCo Warp buffers full in world {world} ({int((flags != 0).sum())} worlds): {', '.join(names)}; "
                f"this run has nconmax={self.nconmax}, njmax={self.njmax} per world. Raise EnvConfig.warp.nconmax / "
                "njmax (e.g. --env warp.nconmax=512) or WarpConfig.contacts_per_pair.")

    def contact_counts(self) -> Tensor:
        """(num_envs,) contacts each world had in its last substep (sizing and diagnostics)."""
        active = wp.to_torch(self.data.contact.worldid)[: int(wp.to_torch(self.data.nacon)[0])]
        return torch.bincount(active.long(), minlength=self.num_envs)

    def apply_forces(self, qfrc: np.ndarray | Tensor) -> None:
        """Generalised forces (num_envs, nv) that every substep of the following steps applies (qfrc_applied, which
        MuJoCo keeps until it is written again; the training's object controller)."""
        self.qfrc_applied.copy_(torch.as_tensor(qfrc, dtype=self.qfrc_applied.dtype, device=self.torch_device))

    def body_inertia(self, body_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(mass (num_envs,), inertia tensor in the body frame (num_envs, 3, 3)) of one body in every world (world w
        reads row w mod rows of a per-task field)."""
        worlds = np.arange(self.num_envs)
        mass, moments, axes = (getattr(self.model, f"body_{name}").numpy() for name in ("mass", "inertia", "iquat"))
        row = lambda field: field[worlds % len(field), body_id]  # noqa: E731
        return row(mass), inertia_in_body_frame(row(moments), row(axes))

    def scale_physics(self, gravity: float, friction: float) -> None:
        """Gravity and every geom's friction at these multiples of the compiled model's (the training assist); the
        device arrays are written in place, so a captured CUDA graph reads the new values."""
        base_gravity, base_friction = self._base_physics
        self.model.opt.gravity.assign(gravity * base_gravity)
        self.model.geom_friction.assign(friction * base_friction)

    def set_state(self, env_ids: np.ndarray | Tensor, qpos: np.ndarray | Tensor,
                  qvel: np.ndarray | Tensor | None = None) -> None:
        """Put worlds at a configuration (time 0, zero velocity unless given) and refresh their sensors."""
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.torch_device)
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.torch_device)
        mask[ids] = True
        self._reset(mask, ids, qpos, qvel)

    def _reset(self, mask: Tensor, ids: Tensor | None = None, qpos=None, qvel=None) -> None:
        kept = self.sensordata.clone()
        self._sync()
        with wp.ScopedDevice(self.device):
            mjw.reset_data(self.model, self.data, reset=wp.from_torch(mask))  # also clears NaNs left by a blow-up
        if ids is not None:
            self.qpos[ids] = torch.as_tensor(qpos, dtype=self.qpos.dtype, device=self.torch_device)
            if qvel is not None:
                self.qvel[ids] = torch.as_tensor(qvel, dtype=self.qvel.dtype, device=self.torch_device)
        self._sync()
        with wp.ScopedDevice(self.device):
            mjw.forward(self.model, self.data)
        self._sync()
        # the forward pass ran in every world: the others keep the sensors of their last substep
        self.sensordata.copy_(torch.where(mask[:, None], self.sensordata, kept))

    def close(self) -> None:
        self._graph = None


def warp_physics(taskset: TaskSet, config: EnvConfig, tasks: Sequence[Task], num_envs: int,
                 device: str | torch.device, charts: Sequence[np.ndarray]) -> tuple[Scene, WarpPhysics, np.ndarray]:
    """(index-layout scene, physics, per-task start configurations) for `BimanualEnv(backend="warp")`; `charts`:
    each task's wrist hinge axes (2, 3, 3; sim/wrist_chart.py)."""
    batched = build_batched_scene(taskset, config.scene, tasks)
    charted = [with_charts(m, c) for m, c in zip(batched.row_models, charts, strict=True)]
    batched = dataclasses.replace(batched, row_models=charted)
    physics = WarpPhysics(batched, num_envs, config.scene.substeps, device, config.warp)
    return batched.scene, physics, batched.initial_qpos
