"""The virtual object controller (DexMachina's, notes/demo-guided-control.md): while a training env tracks (stage 2),
a PD force and torque pull each object towards its demonstration pose at the next control step and carry its
weight, so the teacher first learns to move its hands with objects that follow the path by themselves; the help
fades linearly to zero over training (`AssistConfig.object_steps`), and the hands must then carry the objects.

The pull is an acceleration, scaled by each object's mass and inertia tensor, so one gain suits a 20 g knife and a
300 g mug, and a long thin object is not spun about its thin axis (a scalar inertia blew the knife up):

    F = s · m · (k_p (x̂ − x) + k_d (v̂ − v) − g)        (world frame; g: the gravity the physics runs at)
    τ = s · I (k_p θ − k_d ω)                          (body frame, I the 3 × 3 tensor; θ: rotation vector q → q̂)

s is the fading scale, v̂ the demonstration's velocity at the tracking clock. The forces enter MuJoCo as
generalised forces on the objects' free joints (`qfrc_applied`), whose coordinates are exactly these: linear in the
world frame, angular in the body frame. Stage 1 gets no pull: the gravity and friction assist covers the grasp and
lift, and what the teachers miss is the tracking (BENCHMARKS.md, session 7). Evaluation, baselines and students
never run it (`env_config.without_training_aids`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from bidexhd.sim.torch_rotations import quat_conjugate, quat_multiply, rotation_vector


def guide_wrench(*, pos: Tensor, quat: Tensor, linear_velocity: Tensor, angular_velocity: Tensor,
                 target_pos: Tensor, target_quat: Tensor, target_velocity: Tensor, mass: Tensor, inertia: Tensor,
                 gravity: Tensor, scale: Tensor, stiffness: float, damping: float) -> Tensor:
    """(M, 6) generalised force on M free objects (see the module doc): force (world) then torque (body frame).

    pos, linear_velocity, target_pos, target_velocity (M, 3) world; quat, target_quat (M, 4) w-x-y-z;
    angular_velocity (M, 3) body frame (a free joint's qvel[3:6]); mass (M,); inertia (M, 3, 3) about the centre of
    mass in the body frame; gravity (3,); scale (M,) the fading help, 0 where an object gets none.
    """
    accel = stiffness * (target_pos - pos) + damping * (target_velocity - linear_velocity) - gravity
    force = mass[:, None] * accel
    error = rotation_vector(quat_multiply(quat_conjugate(quat), target_quat))  # q⁻¹ q̂: in the body frame
    torque = (inertia @ (stiffness * error - damping * angular_velocity)[:, :, None])[:, :, 0]
    return scale[:, None] * torch.cat((force, torque), dim=1)
