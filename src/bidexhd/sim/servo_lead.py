"""Commanded references that lead their poses by each joint's servo lag.

Every joint is driven by a position servo: force kp (u − q) − kv q̇, and the joint's own damping d. Chasing a
target that moves at a steady speed v, such a servo settles (kv + d) / kp · v behind it. With the floating
wrist's gains that lag is 0.06 s on the slides and 0.14 s on the hinges, and 0.067 s on the LEAP fingers: a
reference wrist turning at 10 rad/s (a pour) is followed 1.4 rad late, and the object it holds trails its path
by centimetres. Commanding u = r + lead · τ · ṙ, with ṙ the reference's own velocity, cancels that lag for the
reference's motion (the feedforward that a servo without a velocity input lacks). The poses themselves (what a
reference-state start puts the hand in) are unchanged.
"""

from __future__ import annotations

import numpy as np

from bidexhd.sim.scene import Scene


def servo_lags(scene: Scene) -> np.ndarray:
    """(2, 22) s: (kv + d) / kp of each side's joints, in `SideIndex.qpos_adr` order (left, then right)."""
    model = scene.model
    lags = []
    for index in (scene.left, scene.right):
        kp = model.actuator_gainprm[index.actuator_ids, 0]
        kv = -model.actuator_biasprm[index.actuator_ids, 2]
        lags.append((kv + model.dof_damping[index.dof_adr]) / kp)
    return np.stack(lags)


def commanded(rows: np.ndarray, lags: np.ndarray, dt: float, lead: float) -> np.ndarray:
    """(T, 2, 22): reference rows (T, 2, 22) at the control step dt, each led by `lead` × its servo lag times its
    velocity (central differences; zero on the last row, which the env holds)."""
    if lead == 0.0 or len(rows) < 2:
        return rows
    velocity = np.gradient(rows, dt, axis=0)
    velocity[-1] = 0.0
    return rows + lead * lags[None] * velocity
