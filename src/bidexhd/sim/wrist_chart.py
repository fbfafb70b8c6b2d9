"""Charts of the floating wrist's three hinges, chosen per task and side away from gimbal lock.

The floating wrist turns the hand with three hinges in a row (x, then y, then z: intrinsic Euler angles). At a
middle angle of ±90° the first and last axes line up (gimbal lock): there, a small turn of the palm needs large
and opposite turns of the first and last hinges, and the position servos that drive them lag far behind. With
the world-aligned axes the lock is a palm turned 90° about the world y axis from palm-down: the palm facing the
other hand, which is how people hold cups, bottles and mugs. Measured on the default suite (session 13,
BENCHMARKS.md): 28 of 43 tasks bring a reference hand within 0.37 rad of the lock during their episode, and the
replayed references of pour trail their wrist hinges by 1.0–2.2 rad there.

A chart C (a rotation) turns the hinge axes to C's columns: the hand's rotation is then C · Rxyz(a, b, c) · Cᵀ,
so q = 0 is still the palm-down start and only where the lock lies moves. `choose_chart` picks, from a fixed set
of rotations, the one whose lock is farthest from every palm rotation of the episode; the world-aligned chart
is kept wherever it already keeps `keep_margin` from the lock, so tasks far from it are unchanged.
"""

from __future__ import annotations

import copy
import warnings

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import leap_constants as leap

HINGES = leap.WRIST_JOINTS[3:]
IDENTITY = np.eye(3)
CANDIDATES = 512
"""Random rotations (a fixed seed) the chart is chosen from, besides the world-aligned one."""


def identity_charts() -> np.ndarray:
    """(2, 3, 3): both sides on the world-aligned chart."""
    return np.stack([IDENTITY, IDENTITY])


def lock_distance(rotations: np.ndarray, charts: np.ndarray) -> np.ndarray:
    """(K,) rad: for each chart (K, 3, 3), the smallest distance of the episode's hinge rotations (T, 3, 3) from
    its lock, π/2 − max_t |b_t|, where sin b = x·(H z) for the chart's first and last axes x, z."""
    x, z = charts[:, :, 0], charts[:, :, 2]
    sine = np.abs(np.einsum("ki,tij,kj->kt", x, rotations, z))
    return np.pi / 2 - np.arcsin(np.clip(sine, 0.0, 1.0)).max(axis=1)


def choose_chart(rotations: np.ndarray, keep_margin: float, candidates: int = CANDIDATES) -> np.ndarray:
    """The chart (3, 3) for one side's hinge rotations (T, 3, 3) of an episode: the world-aligned one if it keeps
    `keep_margin` rad from the lock, else the candidate farthest from it (deterministic)."""
    if lock_distance(rotations, IDENTITY[None])[0] >= keep_margin:
        return IDENTITY.copy()
    charts = np.concatenate([IDENTITY[None], Rotation.random(candidates, random_state=0).as_matrix()])
    return charts[int(np.argmax(lock_distance(rotations, charts)))]


def hinge_angles(rotation: np.ndarray, chart: np.ndarray) -> np.ndarray:
    """(..., 2, 3): both Euler solutions (a, b, c) of hinge rotations (..., 3, 3) on a chart, the second wrapped
    to ±π."""
    rotation = np.asarray(rotation, dtype=float)
    with warnings.catch_warnings():  # at the lock any split of the outer turn is exact: scipy's choice is one
        warnings.filterwarnings("ignore", "Gimbal lock detected", UserWarning)
        euler = Rotation.from_matrix((chart.T @ rotation @ chart).reshape(-1, 3, 3)).as_euler("XYZ")
    a, b, c = euler.T
    wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    both = np.stack([np.stack([a, b, c], -1), np.stack([wrap(a + np.pi), wrap(np.pi - b), wrap(c + np.pi)], -1)], 1)
    return both.reshape(*rotation.shape[:-2], 2, 3)


def hinge_rotation(angles: np.ndarray, chart: np.ndarray) -> np.ndarray:
    """(3, 3): the rotation the hinges make at these angles on a chart (the inverse of `hinge_angles`)."""
    return chart @ Rotation.from_euler("XYZ", angles).as_matrix() @ chart.T


def with_charts(model: mujoco.MjModel, charts: np.ndarray) -> mujoco.MjModel:
    """A copy of a floating-wrist model whose hinge axes follow the charts (2, 3, 3; left, right); the model itself
    where both charts are the world-aligned one."""
    if np.allclose(charts, IDENTITY):
        return model
    charted = copy.deepcopy(model)
    for chart, side in zip(charts, leap.SIDES, strict=True):
        for k, name in enumerate(HINGES):
            charted.jnt_axis[charted.joint(f"{leap.PREFIX[side]}{name}").id] = chart[:, k]
    return charted
