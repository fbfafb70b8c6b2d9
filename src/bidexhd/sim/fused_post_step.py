"""`FusedPostStep`: the torch face of `fused_step.post_step` for a CPU `BimanualEnv`.

It gathers the kernel's constant inputs once through public methods (`BimanualEnv.read_columns`,
`StageTracker.numpy_views`, `EpisodeMetrics.numpy_views`: the kernel updates the stage and metric state in place,
so it must keep its storage: StageTracker.reset, EpisodeMetrics.finish and the env's episode clock assign in place),
and hands the step's results back as torch tensors that share the kernel's fresh arrays.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from bidexhd.sim import fused_step as kernel
from bidexhd.sim.observation_layout import QUANTITY_SIZE
from bidexhd.sim.observations import quantity_views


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
        self._shapes = (2 * n, env.observation_size, n)
        self._episode_step, self._no_blow_up = env.episode_step.numpy(), np.zeros(n, np.bool_)
        self.observations: Tensor | None = None
        self._quantities: np.ndarray | None = None

    def run(self, advance: bool, blown: np.ndarray | None = None) -> tuple[dict, Tensor, Tensor, bool]:
        """Run the kernel on the physics' current state: reward terms {name: {side: (N,)}}, terminated and
        truncated (N, 1) bool, whether any episode ends; with `advance` False only the observations are
        refreshed (the rest is then not meaningful)."""
        rows, size, n = self._shapes
        out = kernel.Outputs(np.empty((rows, QUANTITY_SIZE), np.float32), np.empty((rows, size), np.float32),
                             np.zeros((2, len(kernel.TERM_KEYS), n), np.float32), np.zeros((n, 1), np.bool_),
                             np.zeros((n, 1), np.bool_))
        env = self.env
        done = kernel.post_step(advance, env.physics.state, env.physics.sensordata, self.params, self.layout,
                                self.task, self.stages, self.metrics, env.prev_action.numpy(), out,
                                self._no_blow_up if blown is None else blown, self._episode_step,
                                self._episode_limit, self.reference)
        self.observations, self._quantities = torch.from_numpy(out.observations), out.quantities
        left, right = (side.unbind(0) for side in torch.from_numpy(out.terms))  # one call makes all six views
        by_side = {name: {"left": a, "right": b} for name, a, b in zip(kernel.TERM_KEYS, left, right, strict=True)}
        return by_side, torch.from_numpy(out.terminated), torch.from_numpy(out.truncated), done > 0

    def current_observations(self) -> Tensor:
        """The observations (2N, size) of the physics' current state: the last run's, or a fresh read after
        restarts."""
        if self.observations is None:
            self.run(advance=False)
        return self.observations

    def quantities(self) -> dict[str, Tensor]:
        """The current quantities in BimanualEnv._read's keys and shapes (views, no copies)."""
        self.current_observations()
        return quantity_views(torch.from_numpy(self._quantities))

    def invalidate(self) -> None:
        """Some envs were restarted: the cached observations no longer hold."""
        self.observations = self._quantities = None
