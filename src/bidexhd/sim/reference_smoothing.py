"""Smoothing of the reference hands: a zero-phase Gaussian, a joint rate limiter that brakes ahead, the joint
ranges; and resampling from the demonstration's rate to the tracking clock."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.reference_config import ReferenceConfig
from bidexhd.sim.scene import Scene


def _joint_limits(scene: Scene) -> np.ndarray:
    return np.stack([scene.sides[s].ctrl_range for s in leap.SIDES])  # (2, 22, 2)


def rate_bounds(config: ReferenceConfig, embodiment: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint (22,) velocity and acceleration bounds per control step."""
    slide, hinge, finger = range(3)
    kinds = ([slide] * 3 + [hinge] * 3) if embodiment == "floating" else [hinge] * leap.WRIST_DOF
    kinds += [finger] * leap.HAND_DOF
    return np.array([config.max_velocity[k] for k in kinds]), np.array([config.max_acceleration[k] for k in kinds])


def limit_rates(values: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """Follow `values` (T, J) from its first row with |Δ| ≤ max_velocity and |Δ²| ≤ max_acceleration per step,
    braking ahead so as not to overshoot: a step v toward a target d away is allowed while the stopping distance
    v + (v − a) + … ≈ v (v / a + 1) / 2 stays within d, i.e. v ≤ a (√(1 + 8 d / a) − 1) / 2."""
    out = np.empty_like(values)
    out[0], x, v = values[0], values[0].copy(), np.zeros(values.shape[1])
    a = max_acceleration
    for t in range(1, len(values)):
        error = values[t] - x
        braking = a * (np.sqrt(1.0 + 8.0 * np.abs(error) / a) - 1.0) / 2.0
        wanted = np.sign(error) * np.minimum(np.minimum(max_velocity, braking), np.abs(error))
        v = np.clip(wanted, v - a, v + a)
        x = x + v
        out[t] = x
    return out


def resample(values: np.ndarray, f: int) -> np.ndarray:
    """Demo-rate rows (n, ...) to the tracking clock: row k at demo time k / f, linearly interpolated."""
    times = np.arange((len(values) - 1) * f + 1) / f
    low = np.floor(times).astype(int)
    high = np.minimum(low + 1, len(values) - 1)
    w = (times - low).reshape(-1, *([1] * (values.ndim - 1)))
    return (1 - w) * values[low] + w * values[high]


def smooth(whole: np.ndarray, scene: Scene, config: ReferenceConfig) -> np.ndarray:
    """Zero-phase Gaussian, then the rate limiter, then the joint ranges; (T, 2, 22)."""
    velocity, acceleration = rate_bounds(config, scene.config.embodiment)
    out = np.empty_like(whole)
    limits = _joint_limits(scene)
    for s in range(2):
        values = whole[:, s]
        if config.smoothing_sigma > 0:
            values = gaussian_filter1d(values, config.smoothing_sigma, axis=0, mode="nearest")
            values[0] = whole[0, s]  # the episode's initial pose stays exact
        values = limit_rates(values, velocity, acceleration)
        out[:, s] = np.clip(values, limits[s, :, 0], limits[s, :, 1])
    return out
