"""Batched MuJoCo stepping with `mujoco.rollout` threads: one world per env, no Python loop over worlds.

Worlds may use different models (one per task: different object meshes) as long as they share a size
signature. The full physics state (time, qpos, qvel, act, ...) and the sensor values after the last
substep are kept as (num_envs, ·) arrays that observations and rewards read without copying per world.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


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
        self.nthread = max(1, nthread)
        self.max_qvel = max_qvel
        self.nstate = mujoco.mj_stateSize(first, STATE_SPEC)
        self.qpos_slice = slice(1, 1 + first.nq)
        self.qvel_slice = slice(1 + first.nq, 1 + first.nq + first.nv)
        self.datas = [mujoco.MjData(first) for _ in range(self.nthread)]
        self._scratch = {}  # per-model MjData for mj_forward after resets
        self.state = np.zeros((self.num_envs, self.nstate))
        self.sensordata = np.zeros((self.num_envs, first.nsensordata))
        self._state_out = np.zeros((self.num_envs, substeps, self.nstate))
        self._sensor_out = np.zeros((self.num_envs, substeps, first.nsensordata))
        self._control = np.zeros((self.num_envs, substeps, first.nu))
        self._runner = rollout.Rollout(nthread=self.nthread) if self.nthread > 1 else None

    @property
    def qpos(self) -> np.ndarray:
        return self.state[:, self.qpos_slice]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, self.qvel_slice]

    def step(self, ctrl: np.ndarray) -> np.ndarray:
        """Advance every world; return a bool mask of worlds whose physics blew up (state left as is)."""
        time_before = self.state[:, 0].copy()
        self._control[:] = ctrl[:, None, :]  # skip_checks needs the control spelled out for every substep
        kwargs = dict(control=self._control, nstep=self.substeps, state=self._state_out,
                      sensordata=self._sensor_out, skip_checks=True)
        initial = np.ascontiguousarray(self.state)
        if self._runner is not None:
            self._runner.rollout(self.models, self.datas, initial, **kwargs)
        else:
            rollout.rollout(self.models, self.datas[0], initial, **kwargs)
        np.copyto(self.state, self._state_out[:, -1])
        np.copyto(self.sensordata, self._sensor_out[:, -1])
        finite = np.isfinite(self.state).all(axis=1) & np.isfinite(self.sensordata).all(axis=1)
        # MuJoCo resets a diverging world to qpos0 and time 0 by itself: a clock that went back is a blow-up.
        went_back = self.state[:, 0] < time_before + 0.5 * self.substeps * self._timesteps()
        too_fast = np.abs(np.nan_to_num(self.qvel, nan=np.inf)).max(axis=1) > self.max_qvel
        return ~finite | went_back | too_fast

    def _timesteps(self) -> np.ndarray:
        if not hasattr(self, "_dt"):
            self._dt = np.array([m.opt.timestep for m in self.models])
        return self._dt

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Put worlds at a configuration (time 0, zero velocity unless given) and refresh their sensors."""
        for row, env in enumerate(np.asarray(env_ids)):
            model = self.models[env]
            data = self._scratch.setdefault(id(model), mujoco.MjData(model))
            mujoco.mj_resetData(model, data)
            data.qpos[:] = qpos[row]
            if qvel is not None:
                data.qvel[:] = qvel[row]
            mujoco.mj_forward(model, data)
            mujoco.mj_getState(model, data, self.state[env], STATE_SPEC)
            self.sensordata[env] = data.sensordata

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()
            self._runner = None
