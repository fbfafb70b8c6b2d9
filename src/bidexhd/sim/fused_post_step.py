"""`FusedPostStep`: the torch face of `fused_step.post_step` for a CPU `BimanualEnv`.

It gathers the kernel's constant inputs once through public methods (`BimanualEnv.read_columns`,
`StageTracker.numpy_views`, `EpisodeMetrics.numpy_views`: the kernel updates the stage and metric state in place,
so it must keep its storage: StageTracker.reset, EpisodeMetrics.finish and the env's episode clock assign in place),
and hands the step's results back as torch tensors that share the kernel's output arrays.

The outputs live in two slots made once, written in turn by successive steps, with their torch views made once
too: making fresh arrays and views each step cost ~100 µs per step at 16 envs, right after the physics (BENCHMARKS.md,
issue 14, session 21). So a step's tensors stay valid through the next step (skrl's memory records them then, beside
the next step's) and are overwritten by the step after it or by a reset: clone what is kept longer.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch
from torch import Tensor

from bidexhd.sim import fused_step as kernel
from bidexhd.sim.leap_constants import SIDES
from bidexhd.sim.observation_layout import QUANTITY_SIZE
from bidexhd.sim.observations import quantity_views


class _Slot(NamedTuple):
    """One step's kernel outputs and the views the env hands out."""

    arrays: kernel.Outputs
    observations: dict[str, Tensor]  # by side, (N, size) each
    quantities: dict[str, Tensor]  # observations.quantity_views of the state read
    terms: dict[str, dict[str, Tensor]]  # {name: {side: (N,)}}
    terminated: Tensor  # (N, 1) bool
    truncated: Tensor  # (N, 1) bool


def _slot(rows: int, size: int, n: int) -> _Slot:
    out = kernel.Outputs(np.zeros((rows, QUANTITY_SIZE), np.float32), np.zeros((rows, size), np.float32),
                         np.zeros((2, len(kernel.TERM_KEYS), n), np.float32), np.zeros((n, 1), np.bool_),
                         np.zeros((n, 1), np.bool_))
    observations = dict(zip(SIDES, torch.from_numpy(out.observations).chunk(2, dim=0), strict=True))
    left, right = (side.unbind(0) for side in torch.from_numpy(out.terms))
    terms = {name: {"left": a, "right": b} for name, a, b in zip(kernel.TERM_KEYS, left, right, strict=True)}
    return _Slot(out, observations, quantity_views(torch.from_numpy(out.quantities)), terms,
                 torch.from_numpy(out.terminated), torch.from_numpy(out.truncated))


class FusedPostStep:
    def __init__(self, env):
        self.env, n, data = env, env.num_envs, env.task_data
        self.params = kernel.params_from_config(env.config, env.scene.table_height, env.workspace_centre)
        columns = env.read_columns()
        self.layout = kernel.Layout(  # state columns: time, qpos, qvel, ...
            qpos_cols=columns.qpos + env.physics.qpos_slice.start, qvel_cols=columns.dof + env.physics.qvel_slice.start,
            sensor_cols=columns.sensor, low=columns.low, span=columns.span)
        local = data.grasp_centre_local if env.config.reward.use_grasp_centre else data.geometric_centre_local
        self.task = kernel.TaskArrays(
            centre_local=local.numpy(), reference_pos=data.reference_pos.numpy(),
            reference_quat=data.reference_quat.numpy(), track_pos=data.track_pos.numpy(),
            track_quat=data.track_quat.numpy(),
            track_length=data.track_length.numpy(), frequency=data.tracking_frequency.numpy(),
            onehot=env.onehot.numpy(), initial_pos=env.initial_obj_pos.numpy())
        self.stages = kernel.StageArrays(**env.stages.numpy_views())
        self.metrics = kernel.MetricArrays(**env.metrics.numpy_views())
        if env.reference is not None:
            r = env.reference
            self.reference = kernel.ReferenceArrays(r.stage1.numpy(), r.stage1_length.numpy(), r.track.numpy(),
                                                    r.track_length.numpy(), env.reference_next,
                                                    env.feedforward_origin.numpy())
        else:
            placeholder = np.zeros((2 * n, 1, kernel.JOINTS), np.float32)
            lengths = np.ones(n, np.int64)
            self.reference = kernel.ReferenceArrays(placeholder, lengths, placeholder, lengths,
                                                    np.zeros((n, 2 * kernel.JOINTS), np.float32), np.zeros(n, np.int64))
        self._episode_limit = env.episode_limit.numpy()
        self._episode_step, self._no_blow_up = env.episode_step.numpy(), np.zeros(n, np.bool_)
        self._slots = tuple(_slot(2 * n, env.observation_size, n) for _ in range(2))
        self._current = 0  # the slot of the last run
        self._fresh = False  # whether that slot's observations are of the physics' current state
        # Every argument's type is fixed here (the physics', the env's and the slots' arrays keep their storage), so
        # the kernel is called through its compiled entry point: the dispatcher's matching of 14 arguments, 8 of them
        # named tuples, cost ~75 µs per step at 16 envs right after the physics (BENCHMARKS.md, issue 14, session 21).
        self._post_step = kernel.post_step.compile(tuple(numba.typeof(a) for a in self._arguments(False, None)))

    def run(self, advance: bool, blown: np.ndarray | None = None) -> tuple[dict, Tensor, Tensor, bool]:
        """Run the kernel on the physics' current state: reward terms {name: {side: (N,)}}, terminated and
        truncated (N, 1) bool, whether any episode ends; with `advance` False only the slot's state read and
        observations are refreshed (its terms and flags stay the step's)."""
        if advance:  # a new step: the other slot, so that the previous step's tensors stay valid through this one
            self._current ^= 1
        done = self._post_step(*self._arguments(advance, blown))
        self._fresh = True
        slot = self._slots[self._current]
        return slot.terms, slot.terminated, slot.truncated, done > 0

    def _arguments(self, advance: bool, blown: np.ndarray | None) -> tuple:
        env, blown = self.env, self._no_blow_up if blown is None else blown
        if blown.dtype != np.bool_ or blown.shape != self._no_blow_up.shape or not blown.flags.c_contiguous:
            raise TypeError(f"FusedPostStep.run: blown must be a contiguous ({self._no_blow_up.size},) bool array")
        return (advance, env.physics.state, env.physics.sensordata, self.params, self.layout, self.task, self.stages,
                self.metrics, env.prev_action.numpy(), self._slots[self._current].arrays, blown, self._episode_step,
                self._episode_limit, self.reference)

    def current_observations(self) -> dict[str, Tensor]:
        """The observations {side: (N, size)} of the physics' current state: the last run's, or a fresh read
        after restarts."""
        if not self._fresh:
            self.run(advance=False)
        return self._slots[self._current].observations

    def quantities(self) -> dict[str, Tensor]:
        """The current quantities in BimanualEnv._read's keys and shapes (views, no copies)."""
        self.current_observations()
        return self._slots[self._current].quantities

    def invalidate(self) -> None:
        """Some envs were restarted: the current slot's observations no longer hold."""
        self._fresh = False
