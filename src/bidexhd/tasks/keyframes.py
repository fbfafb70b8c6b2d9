"""Reference and end timesteps of a demonstration.

Reference timestep (paper B.1): before grasping, the tool–object distance barely changes, so the reference is the
first frame where the (smoothed) distance differs from its initial value by more than `reference_distance_change`.
Ours, not the paper's: with `reference_contact_distance` set, that change only counts in frames where both hands
touch their objects (a fingertip within that distance of the surface), since motion capture can move an object
before any hand reaches it (GRAB's scissors slide 3 cm while both hands are still 5–15 cm away, which put the
reference, and the grasp taken there, before the grasp). Fallbacks, in order, when no frame changes (e.g. both
objects move rigidly together): the first frame where either object rises more than `fallback_rise`, then
`fallback_fraction` of the length. The end timestep is the last frame where either object still moves faster than
`end_speed`. Which rule fired is recorded on the task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bidexhd.demonstrations.format import Demonstration
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.utils.rotations import quat_to_matrix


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


def fingertip_clearance(fingertips: np.ndarray, pos: np.ndarray, quat: np.ndarray,
                        samples: np.ndarray) -> np.ndarray:
    """(T,): per frame, the distance (m) from the nearest fingertip (T, F, 3) to the nearest surface sample (S, 3,
    object frame) of an object at poses (T, 3), (T, 4)."""
    local = np.einsum("tfi,tij->tfj", fingertips - pos[:, None], quat_to_matrix(quat))
    nearest, _ = cKDTree(samples).query(local.reshape(-1, 3))
    return nearest.reshape(local.shape[:2]).min(axis=1)


def hands_at_objects(demo: Demonstration, tool_samples: np.ndarray, object_samples: np.ndarray,
                     distance: float) -> np.ndarray:
    """(T,) bool: both hands have a fingertip within `distance` of their object's surface (right: tool)."""
    right = fingertip_clearance(demo.right_fingertips, demo.tool_pos, demo.tool_quat, tool_samples)
    left = fingertip_clearance(demo.left_fingertips, demo.object_pos, demo.object_quat, object_samples)
    return (right <= distance) & (left <= distance)


def find_key_frames(demo: Demonstration, config: TaskBuildConfig,
                    at_objects: np.ndarray | None = None) -> KeyFrames:
    """`at_objects` (T,) bool, from `hands_at_objects`: frames where a distance change may mark the reference; where
    it is given and no changed frame has both hands at their objects, the paper's rule stands."""
    window = max(1, round(config.smoothing_seconds * demo.fps)) | 1
    tool, obj = smooth(demo.tool_pos, window), smooth(demo.object_pos, window)
    distance = np.linalg.norm(tool - obj, axis=1)
    changed = np.flatnonzero(np.abs(distance - distance[0]) > config.reference_distance_change)
    touched = changed[at_objects[changed]] if at_objects is not None else changed[:0]
    if touched.size and touched[0] > changed[0]:
        reference, rule = int(touched[0]), "distance-change-at-objects"
    elif changed.size:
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
