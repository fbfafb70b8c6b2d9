"""Reference and end timesteps of a demonstration.

Reference timestep (paper B.1): before grasping, the tool–object distance barely changes, so the
reference is the first frame where the (smoothed) distance differs from its initial value by more
than `reference_distance_change`. Fallbacks, in order, when that never happens (e.g. both objects
move rigidly together): the first frame where either object rises more than `fallback_rise`, then
`fallback_fraction` of the length. The end timestep is the last frame where either object still
moves faster than `end_speed`. Which rule fired is recorded on the task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bidexhd.demonstrations.format import Demonstration
from bidexhd.tasks.config import TaskBuildConfig


@dataclass(frozen=True)
class KeyFrames:
    reference: int
    end: int
    reference_rule: str


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0 with edge padding (keeps the length)."""
    if window <= 1:
        return values
    pad = window // 2
    padded = np.concatenate([np.repeat(values[:1], pad, 0), values, np.repeat(values[-1:], pad, 0)])
    kernel = np.ones(window) / window
    flat = padded.reshape(padded.shape[0], -1)
    out = np.stack([np.convolve(flat[:, i], kernel, mode="valid") for i in range(flat.shape[1])], axis=1)
    return out[: values.shape[0]].reshape(values.shape)


def find_key_frames(demo: Demonstration, config: TaskBuildConfig) -> KeyFrames:
    window = max(1, round(config.smoothing_seconds * demo.fps)) | 1
    tool, obj = smooth(demo.tool_pos, window), smooth(demo.object_pos, window)
    distance = np.linalg.norm(tool - obj, axis=1)
    changed = np.flatnonzero(np.abs(distance - distance[0]) > config.reference_distance_change)
    if changed.size:
        reference, rule = int(changed[0]), "distance-change"
    else:
        rise = np.maximum(tool[:, 2] - tool[0, 2], obj[:, 2] - obj[0, 2])
        risen = np.flatnonzero(rise > config.fallback_rise)
        if risen.size:
            reference, rule = int(risen[0]), "object-rise"
        else:
            reference, rule = int(config.fallback_fraction * (demo.num_frames - 1)), "fraction"
    speed = np.maximum(np.linalg.norm(np.diff(tool, axis=0), axis=1),
                       np.linalg.norm(np.diff(obj, axis=0), axis=1)) * demo.fps
    moving = np.flatnonzero(speed > config.end_speed)
    end = int(moving[-1] + 1) if moving.size else demo.num_frames - 1
    return KeyFrames(reference, max(end, reference), rule)
