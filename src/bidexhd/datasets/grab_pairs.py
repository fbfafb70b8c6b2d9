"""Bimanual demonstrations from pairs of single-hand GRAB clips.

The right-hand clip provides the tool; a second clip, mirrored about x = 0, provides the left hand
and its target object. The clips are aligned at grasp onset (first frame the object rises > 1 cm),
padded with their first/last frames, then pushed apart sideways until every frame is clear of
collisions: object–object > 2 cm, hand–hand keypoints > 4.5 cm, each hand > 3.5 cm from the other
hand's object (grab-motions note §7).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from bidexhd.assets.registry import MIRROR_SUFFIX, AssetRegistry
from bidexhd.datasets.grab import FPS, GRAB_LICENSE, GrabClip
from bidexhd.datasets.surface import SurfaceSampler
from bidexhd.demonstrations.format import Demonstration
from bidexhd.demonstrations.hand_frame import hand_frame_from_mano_joints
from bidexhd.utils.rotations import mirror_object_rotation, mirror_points

ONSET_RISE = 0.01
OBJECT_CLEARANCE = 0.02
HAND_HAND_CLEARANCE = 0.045
HAND_OBJECT_CLEARANCE = 0.035
# Objects whose mesh is its own mirror image (up to noise): no mirrored mesh is needed.
MIRROR_SYMMETRIC = {"bowl", "cup", "wineglass", "waterbottle", "cubesmall", "cubemedium", "cubelarge",
                    "spheresmall", "spheremedium", "spherelarge", "cylindersmall", "cylindermedium",
                    "cylinderlarge", "torussmall", "torusmedium", "toruslarge", "apple"}


class PairingError(ValueError):
    pass


@dataclass(frozen=True)
class Placement:
    pad_right: int
    pad_left: int
    half_separation: float
    object_clearance: float
    hand_hand_clearance: float
    hand_object_clearance: float


def grasp_onset(clip: GrabClip) -> int:
    risen = np.flatnonzero(clip.object_pos[:, 2] > clip.object_pos[0, 2] + ONSET_RISE)
    return int(risen[0]) if risen.size else 0


def frozen(clip: GrabClip) -> GrabClip:
    """The clip held at its first frame: the idle hand of a single-hand export rests in its pre-reach pose."""
    def hold(array: np.ndarray) -> np.ndarray:
        return np.repeat(array[:1], clip.num_frames, axis=0)

    return replace(clip, name=f"{clip.name}@rest", object_pos=hold(clip.object_pos),
                   object_quat=hold(clip.object_quat), keypoints21=hold(clip.keypoints21),
                   wrist_quat=hold(clip.wrist_quat))


def _pad(array: np.ndarray, start: int, length: int) -> np.ndarray:
    end = length - start - array.shape[0]
    return np.concatenate([np.repeat(array[:1], start, 0), array, np.repeat(array[-1:], end, 0)])


def _aligned(clip: GrabClip, start: int, length: int) -> GrabClip:
    return replace(clip, object_pos=_pad(clip.object_pos, start, length),
                   object_quat=_pad(clip.object_quat, start, length),
                   keypoints21=_pad(clip.keypoints21, start, length),
                   wrist_quat=_pad(clip.wrist_quat, start, length))


def _mirrored(clip: GrabClip) -> GrabClip:
    keypoints = mirror_points(clip.keypoints21)
    return replace(clip, object_pos=mirror_points(clip.object_pos),
                   object_quat=mirror_object_rotation(clip.object_quat), keypoints21=keypoints,
                   wrist_quat=hand_frame_from_mano_joints(keypoints, "left"))


def _shifted(clip: GrabClip, dx: float) -> GrabClip:
    offset = np.array([dx, 0.0, 0.0])
    return replace(clip, object_pos=clip.object_pos + offset, keypoints21=clip.keypoints21 + offset)


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between point sets a (N, A, 3) and b (N, B, 3), frame by frame."""
    return min(float(cKDTree(b_t).query(a_t)[0].min()) for a_t, b_t in zip(a, b, strict=True))


def _clearances(right: GrabClip, left: GrabClip, right_surface: SurfaceSampler,
                left_surface: SurfaceSampler) -> tuple[float, float, float]:
    tool_points = right_surface.world_points(right.object_pos, right.object_quat)
    object_points = left_surface.world_points(left.object_pos, left.object_quat)
    hands = _min_distance(right.keypoints21, left.keypoints21)
    hand_object = min(_min_distance(right.keypoints21, object_points),
                      _min_distance(left.keypoints21, tool_points))
    return _min_distance(tool_points, object_points), hands, hand_object


def object_mesh_id(object_name: str, mirrored: bool) -> str:
    needs_mirror = mirrored and object_name not in MIRROR_SYMMETRIC
    return f"grab:{object_name}" + (MIRROR_SUFFIX if needs_mirror else "")


def pair_clips(right_clip: GrabClip, left_clip: GrabClip, registry: AssetRegistry,
               max_half_separation: float = 0.3, coarse_step: float = 0.02,
               resolution: float = 0.0025) -> tuple[Demonstration, Placement]:
    """Align, mirror and place two clips; raise PairingError if no separation is collision-free."""
    onset_r, onset_l = grasp_onset(right_clip), grasp_onset(left_clip)
    pad_r, pad_l = max(0, onset_l - onset_r), max(0, onset_r - onset_l)
    length = max(right_clip.num_frames + pad_r, left_clip.num_frames + pad_l)
    right = _aligned(right_clip, pad_r, length)
    left = _mirrored(_aligned(left_clip, pad_l, length))
    tool_mesh = object_mesh_id(right.object_name, mirrored=False)
    object_mesh = object_mesh_id(left.object_name, mirrored=True)
    right_surface = SurfaceSampler(registry.load(tool_mesh).visual, 4096)
    left_surface = SurfaceSampler(registry.load(object_mesh).visual, 4096)
    def feasible(half: float) -> tuple[float, float, float] | None:
        clear = _clearances(_shifted(right, half), _shifted(left, -half), right_surface, left_surface)
        ok = (clear[0] > OBJECT_CLEARANCE and clear[1] > HAND_HAND_CLEARANCE
              and clear[2] > HAND_OBJECT_CLEARANCE)
        return clear if ok else None

    # Coarse scan outwards, then bisect: clearances grow with separation for every clip we ship.
    low, high, clear = -coarse_step, 0.0, feasible(0.0)
    while clear is None:
        low, high = high, high + coarse_step
        if high > max_half_separation:
            raise PairingError(f"{right_clip.name} + {left_clip.name}: no collision-free lateral placement "
                               f"within ±{max_half_separation} m")
        clear = feasible(high)
    while high - low > resolution and low >= 0:
        mid = 0.5 * (low + high)
        mid_clear = feasible(mid)
        low, high, clear = (low, mid, mid_clear) if mid_clear else (mid, high, clear)
    placement = Placement(pad_r, pad_l, float(high), *clear)
    demo = _demonstration(_shifted(right, high), _shifted(left, -high), tool_mesh, object_mesh, placement)
    return demo, placement


def _demonstration(right: GrabClip, left: GrabClip, tool_mesh: str, object_mesh: str,
                   placement: Placement) -> Demonstration:
    meta = {
        "action": right.verb,
        "tool": right.object_name,
        "object": left.object_name,
        "tool_mesh": tool_mesh,
        "object_mesh": object_mesh,
        "fps": FPS,
        "source": "grab",
        "sequence": f"{right.name}+{left.name}",
        "mirrored": {"left": True, "right": False},
        "license": GRAB_LICENSE,
        "clips": {"right": right.name, "left": left.name},
        "pairing": {
            "pad_right": placement.pad_right,
            "pad_left": placement.pad_left,
            "separation_m": round(2 * placement.half_separation, 4),
            "object_clearance_m": round(placement.object_clearance, 4),
            "hand_hand_clearance_m": round(placement.hand_hand_clearance, 4),
            "hand_object_clearance_m": round(placement.hand_object_clearance, 4),
        },
    }
    for side, clip in (("left", left), ("right", right)):
        if clip.name.endswith("@rest"):
            meta["idle_side"] = side
            meta["idle_note"] = (f"single-hand clip: the {side} hand rests in the clip's first-frame "
                                 "(pre-reach) pose and its object is a copy that stays still on the table")
    return Demonstration(
        meta=meta,
        tool_pos=right.object_pos, tool_quat=right.object_quat,
        object_pos=left.object_pos, object_quat=left.object_quat,
        left_wrist_pos=left.wrist_pos, left_wrist_quat=left.wrist_quat,
        right_wrist_pos=right.wrist_pos, right_wrist_quat=right.wrist_quat,
        left_fingertips=left.fingertips, right_fingertips=right.fingertips,
        left_keypoints21=left.keypoints21, right_keypoints21=right.keypoints21,
    )
