"""The student's per-side observation (paper §4.4): proprioception, the previous action, the next K object positions
and the object's point cloud. No object identifier and no privileged object state.

One flat row per side, rows stacked like the env's (0..N-1 left, N..2N-1 right), in this order:

| block | size | content |
|---|---|---|
| joint_pos … fingertips | 63 | as in the teacher's observation (`bidexhd.sim.observations`): joints, wrist pose, tips |
| prev_action | 22 | previous action in [-1, 1] |
| future | 3 K | the reference positions the own object should reach at the next K tracking indices, minus the object's
  current position: in stage 2 the tracked segment at indices i+1 … i+K (clipped at its end), in stage 1 the
  reference pose x̂_0 repeated K times. K = 0: the block is absent (the paper's masked input) |
| points | 3 P | P points of the own object's surface (left: target object, right: tool), world frame |

Points: every step P of the 4096 surface points pre-sampled at task construction are drawn (uniformly, with
replacement, afresh for each row), moved by the object's current pose and perturbed with Gaussian noise of
std `noise` m. `split_student_observation` cuts a row back into (proprioception + future, points).
"""

from __future__ import annotations

import torch
from torch import Tensor

from bidexhd.sim.observation_layout import student_layout
from bidexhd.sim.task_tensors import SIDE_OBJECT, SIDES
from bidexhd.sim.vector_math import posed_points

K_CHOICES = (0, 1, 2, 5)


def student_observation_size(k_future: int, num_points: int) -> int:
    return sum(size for _, size in student_layout(k_future, num_points))


def split_student_observation(obs: Tensor, num_points: int) -> tuple[Tensor, Tensor]:
    """(rows, size) -> (vector part (rows, 85 + 3K), points (rows, P, 3))."""
    vector, points = obs.split([obs.shape[-1] - 3 * num_points, 3 * num_points], dim=-1)
    return vector, points.reshape(*obs.shape[:-1], num_points, 3)


class StudentObservations:
    """Builds student observations of a `BimanualEnv` from its current step's quantities (`env.quantities()`)."""

    def __init__(self, env, k_future: int, num_points: int, noise: float = 0.002, seed: int = 0):
        if k_future < 0:
            raise ValueError(f"k_future must be >= 0, got {k_future}")
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        self.env, self.k_future, self.num_points, self.noise = env, k_future, num_points, noise
        self.size = student_observation_size(k_future, num_points)
        n, device = env.num_envs, env.device
        meshes = [getattr(env.tasks[i % len(env.tasks)], f"{SIDE_OBJECT[side]}_mesh") for side in SIDES
                  for i in range(n)]
        surfaces = {m: torch.as_tensor(env.taskset.assets[m].surface_points, dtype=torch.float32) for m in set(meshes)}
        if len({s.shape[0] for s in surfaces.values()}) != 1:
            raise ValueError("the task set's objects hold different numbers of surface points")
        self.surface = torch.stack([surfaces[m] for m in meshes]).to(device)  # (2N, 4096, 3) object frame
        self._rows = torch.arange(2 * n, device=device)
        self._generator = torch.Generator(device=device).manual_seed(seed)

    def point_clouds(self, obj_pos: Tensor, obj_quat: Tensor) -> Tensor:
        """(2N, P, 3): P fresh surface samples per row, posed by the object and noised."""
        pool = self.surface.shape[1]
        index = torch.randint(pool, (self.surface.shape[0], self.num_points), generator=self._generator,
                              device=self.surface.device)
        local = self.surface[self._rows[:, None], index]
        points = posed_points(obj_pos[:, None], obj_quat[:, None], local)
        if self.noise > 0:
            points = points + self.noise * torch.randn(points.shape, generator=self._generator, device=points.device)
        return points

    def future_positions(self, obj_pos: Tensor) -> Tensor:
        """(2N, K, 3): the next K reference positions relative to the object (see the module docstring)."""
        env, data = self.env, self.env.task_data
        steps = torch.arange(1, self.k_future + 1, device=obj_pos.device)
        index = env.stages.tracking_index(data.track_length)[:, None] + steps  # (N, K)
        index = torch.minimum(index, (data.track_length - 1)[:, None]).repeat(2, 1)
        tracked = data.track_pos[self._rows[:, None], index]
        stage2 = env.stages.stage2.repeat(2)[:, None, None]
        reference = data.reference_pos[:, None].expand_as(tracked)
        return torch.where(stage2, tracked, reference) - obj_pos[:, None]

    def observe(self) -> Tensor:
        """(2N, size) student observations of the env's current state."""
        q = self.env.quantities()
        n = q["palm_pos"].shape[0]
        blocks = [q["proprio"], self.env.prev_action]
        if self.k_future:
            blocks.append(self.future_positions(q["obj_pos"]).reshape(n, -1))
        blocks.append(self.point_clouds(q["obj_pos"], q["obj_quat"]).reshape(n, -1))
        return torch.nan_to_num(torch.cat(blocks, dim=1), nan=0.0, posinf=0.0, neginf=0.0)
