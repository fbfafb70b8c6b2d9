"""Building blocks of procedural bimanual motion: keyframe tracks, grasps, reach/release, clearance.

Grasps are designed once, for the right hand, in the object frame of an object whose handle points
to +x with the person on -y. The target object sits mirrored (yaw 180 degrees), and every procedural
object is symmetric in y, so the left-hand grasp is the right one reflected in the object's y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation, Slerp

from bidexhd.assets.procedural_meshes import boundary_samples, procedural_features, procedural_mesh
from bidexhd.utils.rotations import MIRROR_X, frame_from_axes, matrix_to_quat

CLEARANCE = 0.025
"""Vertical gap kept between the carried tool and the target wherever they overlap horizontally."""
CLEARANCE_SLOPE = 3.0
"""Beyond CLEARANCE horizontally the gap requirement fades at this slope, so the lift stays smooth."""
TIP_OFFSET = 0.006  # fingertip pad centre off the surface
RIM_ANGLE = np.deg2rad(-40.0)  # rims are pinched on the side facing the person's right
# Open hand, in the right-hand frame (x to the middle knuckle, z out of the palm, y to the little finger).
OPEN_TIPS_RIGHT = np.array([[0.09, -0.055, 0.025], [0.175, -0.03, 0.0], [0.185, 0.0, 0.0],
                            [0.175, 0.025, 0.0]])
PRESHAPE = 0.8  # share of the way from the open hand to the grasp at the pre-grasp pose
REST_OFFSET_RIGHT = np.array([0.05, -0.20, 0.14])  # from the grasp: ~0.25 m back toward the person
_FLIP_Y = np.diag([1.0, -1.0, 1.0])
_Z = np.array([0.0, 0.0, 1.0])


def smoothstep(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile: zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def smooth_track(keys: list[tuple[float, np.ndarray]], t: np.ndarray) -> np.ndarray:
    """(N, d) values through (time, value) keys, min-jerk between consecutive keys, held outside."""
    times = np.array([k[0] for k in keys], dtype=float)
    values = np.array([np.atleast_1d(np.asarray(k[1], dtype=float)) for k in keys])
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = np.maximum(times[seg + 1] - times[seg], 1e-9)
    s = smoothstep((t - times[seg]) / span)[:, None]
    return values[seg] + (values[seg + 1] - values[seg]) * s


def slerp_matrices(r0: np.ndarray, r1: np.ndarray, s: np.ndarray) -> np.ndarray:
    return Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r0, r1])))(np.clip(s, 0.0, 1.0)).as_matrix()


def continuous_quats(matrices: np.ndarray) -> np.ndarray:
    """w-x-y-z quaternions without sign flips between consecutive frames."""
    quats = matrix_to_quat(matrices)
    flips = np.cumsum(np.r_[0, np.einsum("ij,ij->i", quats[1:], quats[:-1]) < 0]) % 2
    return np.where(flips[:, None] == 1, -quats, quats)


@dataclass(frozen=True)
class Grasp:
    """A hand placement in the object frame: wrist position, hand frame and fingertip positions."""

    pos: np.ndarray
    rot: np.ndarray
    tips: np.ndarray

    def mirrored(self) -> Grasp:
        return Grasp(_FLIP_Y @ self.pos, _FLIP_Y @ self.rot @ _FLIP_Y, self.tips @ _FLIP_Y)


def _right_grasp_design(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """(wrist, finger direction, palm normal hint, fingertip hints thumb/index/middle/ring)."""
    f = procedural_features(name)
    g, x, y = f.grasp_point, np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    if f.grasp == "rim":  # pinch: fingers outside and below the rim, thumb inside, palm toward the centre
        out = np.array([np.cos(RIM_ANGLE), np.sin(RIM_ANGLE), 0.0])
        rim = f.radius * out + g[2] * _Z
        middle, tang = rim + 0.01 * out - 0.012 * _Z, np.cross(_Z, out)
        thumb = rim - (0.012 + f.grasp_size) * out + 0.004 * _Z
        hints = [thumb, middle + 0.02 * tang, middle, middle - 0.02 * tang]
        return rim + 0.03 * out + 0.08 * _Z, -_Z - 0.25 * out, -out, hints
    if f.grasp == "loop":  # fingers through the loop from the person's side, thumb on top
        L = f.grasp_size
        inside = g - 0.013 * x
        hints = [g + 0.4 * L * _Z - 0.014 * y, inside + 0.28 * L * _Z, inside, inside - 0.28 * L * _Z]
        return g + 0.03 * x - 0.075 * y, y, -x, hints
    if f.grasp == "bar":  # overhand: palm on top, fingers wrap to the far side
        far = (f.grasp_size / 2 + 0.006) * y
        wrap = g + far - 0.003 * _Z
        hints = [g - far - 0.02 * x, wrap - 0.018 * x, wrap, wrap + 0.018 * x]
        return g - 0.07 * y + 0.045 * _Z, y, -_Z, hints
    L = f.grasp_size  # pistol grip: index on the trigger, thumb over the far side
    hints = [g + 0.3 * L * _Z - 0.022 * y, g - 0.035 * x + 0.38 * L * _Z, g - 0.024 * x + 0.1 * L * _Z,
             g - 0.024 * x - 0.12 * L * _Z]
    return g + 0.055 * x + 0.03 * y + 0.03 * _Z, -x - 0.3 * _Z, -y, hints


def make_grasp(name: str, side: str) -> Grasp:
    """Fingertips go to the outer surface nearest each hint, a pad radius off it."""
    wrist, x_axis, z_hint, hints = _right_grasp_design(name)
    points, normals = boundary_samples(name)
    index = cKDTree(points).query(np.array(hints))[1]
    grasp = Grasp(wrist, frame_from_axes(x_axis, z_hint), points[index] + TIP_OFFSET * normals[index])
    return grasp if side == "right" else grasp.mirrored()


def rest_rotation(side: str) -> np.ndarray:
    right = frame_from_axes(np.array([-0.25, 1.0, -0.3]), -_Z)
    return right if side == "right" else MIRROR_X @ right @ _FLIP_Y


def hand_motion(t: np.ndarray, obj_rot: np.ndarray, obj_pos: np.ndarray, grasp: Grasp,
                times: tuple[float, float, float, float], side: str, rest_offset: np.ndarray):
    """Wrist positions (N, 3), rotations (N, 3, 3) and fingertips (N, 4, 3) of one hand.

    times = (reach start, grasp, release, back at rest). Between grasp and release the hand is rigid
    with the object; before and after it moves rest -> pre-grasp -> grasp and back, closing and
    opening the fingers on the way.
    """
    t_reach, t_grasp, t_release, t_rest = times
    grasp_rot = obj_rot @ grasp.rot
    grasp_pos = obj_pos + obj_rot @ grasp.pos
    tips_hand = (grasp.tips - grasp.pos) @ grasp.rot
    open_tips = OPEN_TIPS_RIGHT if side == "right" else OPEN_TIPS_RIGHT @ _FLIP_Y
    rest_rot = rest_rotation(side)
    # Back off along the palm normal and up, so the fingers close onto the object rather than into it.
    pre, post = (grasp_pos[i] - 0.05 * grasp_rot[i][:, 2] + 0.04 * _Z for i in (0, -1))
    t_pre, t_post = t_reach + 0.65 * (t_grasp - t_reach), t_release + 0.35 * (t_rest - t_release)

    before, after = t < t_grasp, t > t_release
    pos, rot = grasp_pos.copy(), grasp_rot.copy()
    start, end = grasp_pos[0], grasp_pos[-1]
    pos[before] = smooth_track([(t_reach, start + rest_offset), (t_pre, pre), (t_grasp, start)], t[before])
    pos[after] = smooth_track([(t_release, end), (t_post, post), (t_rest, end + rest_offset)], t[after])
    turn_in = smoothstep((t[before] - t_reach) / (t_pre - t_reach))
    turn_out = smoothstep((t[after] - t_post) / (t_rest - t_post))
    rot[before] = slerp_matrices(rest_rot, grasp_rot[0], turn_in)
    rot[after] = slerp_matrices(grasp_rot[-1], rest_rot, turn_out)
    # The fingers pre-shape during transport (as people do) and close or open fully near the object.
    closed = np.ones(len(t))
    closed[before] = smooth_track([(t_reach, 0.0), (t_pre, PRESHAPE), (t_grasp, 1.0)], t[before])[:, 0]
    closed[after] = smooth_track([(t_release, 1.0), (t_post, PRESHAPE), (t_rest, 0.0)], t[after])[:, 0]
    local = open_tips + closed[:, None, None] * (tips_hand - open_tips)
    tips = pos[:, None] + np.einsum("nij,nkj->nki", rot, local)
    return pos, rot, tips


def clearance_lift(tool_name: str, tool_rot: np.ndarray, tool_pos: np.ndarray,
                   obj_name: str, obj_rot: np.ndarray, obj_pos: np.ndarray) -> np.ndarray:
    """(N,) upward shift that keeps the tool CLEARANCE above every target point under its footprint.

    Target points within CLEARANCE of the tool's xy box count fully; farther ones fade out with their
    horizontal distance, so the shift is continuous in time and zero while the two are far apart.
    """
    tool_pts, obj_hull_pts = np.vstack(procedural_mesh(tool_name)[1]), np.vstack(procedural_mesh(obj_name)[1])
    tool_w = tool_pts @ tool_rot.transpose(0, 2, 1) + tool_pos[:, None]
    lo, hi = tool_w[..., :2].min(axis=1)[:, None], tool_w[..., :2].max(axis=1)[:, None]
    low = tool_w[..., 2].min(axis=1)
    # Only frames where some target point could still reach the tool need the dense surface samples.
    obj_hull_w = obj_hull_pts @ obj_rot.transpose(0, 2, 1) + obj_pos[:, None]
    box_gap = np.maximum(np.maximum(lo[:, 0] - obj_hull_w[..., :2].max(axis=1),
                                    obj_hull_w[..., :2].min(axis=1) - hi[:, 0]), 0.0)
    reach = CLEARANCE + (obj_hull_w[..., 2].max(axis=1) + CLEARANCE - low) / CLEARANCE_SLOPE
    frames = np.flatnonzero(np.linalg.norm(box_gap, axis=1) < reach)
    lift = np.zeros(len(tool_pos))
    if len(frames):
        obj_pts = np.vstack([boundary_samples(obj_name)[0], obj_hull_pts])
        obj_w = obj_pts @ obj_rot[frames].transpose(0, 2, 1) + obj_pos[frames, None]
        outside = np.maximum(np.maximum(lo[frames] - obj_w[..., :2], obj_w[..., :2] - hi[frames]), 0.0)
        fade = CLEARANCE_SLOPE * np.maximum(np.linalg.norm(outside, axis=-1) - CLEARANCE, 0.0)
        lift[frames] = np.maximum((obj_w[..., 2] + CLEARANCE - fade).max(axis=1) - low[frames], 0.0)
    return lift
