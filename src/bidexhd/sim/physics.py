"""Batched MuJoCo stepping with `mujoco.rollout`: one world per env, no Python loop over worlds.

Worlds may use different models (one per task: different object meshes). A `mujoco.rollout` call needs
all its models to share MuJoCo's full size signature (geoms and meshes included) and MjData made from
such a model, so worlds are cut into chunks of one model each; `nthread` worker threads run the chunks
(rollout releases the GIL), each chunk with its own MjData. The full physics state (time, qpos, qvel,
act, ...) and the sensor values after the last substep are kept as (num_envs, ·) arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from bidexhd.utils.rotations import quat_to_matrix

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class _Chunk:
    """Consecutive work for one thread: worlds that share one model."""

    models: list[mujoco.MjModel]
    env_ids: np.ndarray
    data: mujoco.MjData
    state_out: np.ndarray
    sensor_out: np.ndarray
    control: np.ndarray


def inertia_in_body_frame(moments: np.ndarray, iquat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) inertia tensors about the centre of mass in the body frame, from MuJoCo's principal moments
    (`body_inertia`, (..., 3)) and the principal axes' orientation (`body_iquat`, (..., 4) w-x-y-z)."""
    axes = quat_to_matrix(iquat)
    return axes @ (moments[..., :, None] * np.swapaxes(axes, -1, -2))


def make_chunks(models: Sequence[mujoco.MjModel], substeps: int, nthread: int) -> list[list[_Chunk]]:
    """Group worlds by model, split big groups so every thread gets work, balance chunks over threads."""
    by_model: dict[int, list[int]] = {}
    for env, model in enumerate(models):
        by_model.setdefault(id(model), []).append(env)
    largest = math.ceil(len(models) / nthread)
    pieces = [ids[i : i + largest] for ids in by_model.values() for i in range(0, len(ids), largest)]
    per_thread: list[list[_Chunk]] = [[] for _ in range(nthread)]
    load = [0] * nthread
    for ids in sorted(pieces, key=len, reverse=True):
        model = models[ids[0]]
        nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        chunk = _Chunk([model] * len(ids), np.array(ids), mujoco.MjData(model),
                       np.zeros((len(ids), substeps, nstate)), np.zeros((len(ids), substeps, model.nsensordata)),
                       np.zeros((len(ids), substeps, model.nu)))
        thread = int(np.argmin(load))
        per_thread[thread].append(chunk)
        load[thread] += len(ids)
    return [chunks for chunks in per_thread if chunks]


class BatchedPhysics:
    """`num_envs` worlds stepped `substeps` physics steps per control step."""

    def __init__(self, models: Sequence[mujoco.MjModel], substeps: int, nthread: int, max_qvel: float = 1e3):
        self.models = list(models)
        first = self.models[0]
        signature = (first.nq, first.nv, first.nu, first.na, first.nsensordata)
        for i, model in enumerate(self.models):
            if (model.nq, model.nv, model.nu, model.na, model.nsensordata) != signature:
                raise ValueError(f"world {i}: model size signature differs from world 0 (nq, nv, nu, na, nsensor)")
        self.num_envs = len(self.models)
        self.substeps = substeps
        self.max_qvel = max_qvel
        self.nstate = mujoco.mj_stateSize(first, STATE_SPEC)
        self.qpos_slice = slice(1, 1 + first.nq)
        self.qvel_slice = slice(1 + first.nq, 1 + first.nq + first.nv)
        self.state = np.zeros((self.num_envs, self.nstate))
        self.sensordata = np.zeros((self.num_envs, first.nsensordata))
        self.timestep = np.array([m.opt.timestep for m in self.models])
        self.threads = make_chunks(self.models, substeps, max(1, nthread))
        # the calling thread runs the first share itself; the pool runs the others
        self._pool = ThreadPoolExecutor(len(self.threads) - 1) if len(self.threads) > 1 else None
        self._ctrl = np.zeros((self.num_envs, first.nu))
        self._nu, self._control_spec = first.nu, int(mujoco.mjtState.mjSTATE_CTRL)
        self._qfrc: np.ndarray | None = None  # generalised forces held over the next steps (`apply_forces`)
        self._scratch: dict[int, mujoco.MjData] = {}  # per model, for resets
        self._base_physics = {id(m): (m.opt.gravity.copy(), m.geom_friction.copy()) for m in self.models}

    @property
    def nthread(self) -> int:
        return len(self.threads)

    @property
    def qpos(self) -> np.ndarray:
        return self.state[:, self.qpos_slice]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, self.qvel_slice]

    def _run(self, chunks: list[_Chunk]) -> None:
        for chunk in chunks:
            if self._qfrc is None:
                chunk.control[:] = self._ctrl[chunk.env_ids, None, :]  # skip_checks wants every substep's control
            else:
                chunk.control[:, :, : self._nu] = self._ctrl[chunk.env_ids, None, :]
                chunk.control[:, :, self._nu :] = self._qfrc[chunk.env_ids, None, :]
            rollout.rollout(chunk.models, chunk.data, self.state[chunk.env_ids], chunk.control,
                            control_spec=self._control_spec, nstep=self.substeps, state=chunk.state_out,
                            sensordata=chunk.sensor_out, skip_checks=True)
            self.state[chunk.env_ids] = chunk.state_out[:, -1]
            self.sensordata[chunk.env_ids] = chunk.sensor_out[:, -1]

    def step(self, ctrl: np.ndarray) -> np.ndarray:
        """Advance every world; return a bool mask of worlds whose physics blew up (state left as is)."""
        time_before = self.state[:, 0].copy()
        self._ctrl[:] = ctrl
        futures = [self._pool.submit(self._run, chunks) for chunks in self.threads[1:]] if self._pool else []
        self._run(self.threads[0])
        for future in futures:
            future.result()
        finite = np.isfinite(self.state).all(axis=1) & np.isfinite(self.sensordata).all(axis=1)
        # MuJoCo resets a diverging world to qpos0 and time 0 by itself: a clock that went back is a blow-up.
        went_back = self.state[:, 0] < time_before + 0.5 * self.substeps * self.timestep
        too_fast = np.abs(np.nan_to_num(self.qvel, nan=np.inf)).max(axis=1) > self.max_qvel
        return ~finite | went_back | too_fast

    def apply_forces(self, qfrc: np.ndarray) -> None:
        """Generalised forces (num_envs, nv) that every substep of the following steps applies (qfrc_applied; the
        training's object controller); rollout then reads them as part of each step's control."""
        if self._qfrc is None:
            self._qfrc = np.zeros((self.num_envs, self.models[0].nv))
            self._control_spec |= int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
            for chunk in (c for chunks in self.threads for c in chunks):
                chunk.control = np.zeros((*chunk.control.shape[:2], self._nu + self._qfrc.shape[1]))
        self._qfrc[:] = qfrc

    def body_inertia(self, body_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(mass (num_envs,), inertia tensor in the body frame (num_envs, 3, 3)) of one body in every world."""
        return (np.array([m.body_mass[body_id] for m in self.models]),
                inertia_in_body_frame(np.stack([m.body_inertia[body_id] for m in self.models]),
                                      np.stack([m.body_iquat[body_id] for m in self.models])))

    def scale_physics(self, gravity: float, friction: float) -> None:
        """Gravity and every geom's friction at these multiples of the compiled model's (the training assist)."""
        for model in {id(m): m for m in self.models}.values():
            base_gravity, base_friction = self._base_physics[id(model)]
            model.opt.gravity[:] = gravity * base_gravity
            model.geom_friction[:] = friction * base_friction

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Put worlds at a configuration (time 0, zero velocity unless given) and refresh their sensors."""
        for row, env in enumerate(np.asarray(env_ids)):
            model = self.models[env]
            if id(model) not in self._scratch:
                self._scratch[id(model)] = mujoco.MjData(model)
            data = self._scratch[id(model)]
            mujoco.mj_resetData(model, data)
            data.qpos[:] = qpos[row]
            if qvel is not None:
                data.qvel[:] = qvel[row]
            mujoco.mj_forward(model, data)
            mujoco.mj_getState(model, data, self.state[env], STATE_SPEC)
            self.sensordata[env] = data.sensordata

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
