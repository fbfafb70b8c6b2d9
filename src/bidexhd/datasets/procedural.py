"""Deterministic procedural bimanual demonstrations for the paper's 16 sub-task triplets.

A demonstration is scripted, not recorded: both objects rest on the table (tool on +x for the right
hand, target on -x for the left), the hands idle, reach and grasp, the left hand lifts the target a
little and holds it while the right hand carries the tool over it, performs the category motion and
puts everything back. Objects move rigidly with their hands, and the tool is lifted wherever needed
to stay clear of the target, so the motion is collision-free. The seed varies timing, placement,
tilt angles and lift heights.
"""

from __future__ import annotations

import zlib

import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.assets.procedural_meshes import (
    NUM_VARIANTS,
    parse_procedural_name,
    procedural_features,
    procedural_mesh,
)
from bidexhd.datasets.procedural_motion import (
    CLEARANCE,
    CLEARANCE_SLOPE,
    REST_OFFSET_RIGHT,
    clearance_lift,
    continuous_quats,
    hand_motion,
    make_grasp,
    smooth_track,
)
from bidexhd.demonstrations.format import Demonstration

ACTIONS = ("dust", "empty", "pour in some", "put out", "skim off", "smear")
PROCEDURAL_TRIPLETS: list[tuple[str, str, str]] = [
    ("empty", "bowl", "bowl"), ("empty", "bowl", "plate"), ("empty", "cup", "plate"),
    ("empty", "teapot", "plate"), ("empty", "teapot", "teapot"),
    ("pour in some", "cup", "cup"), ("pour in some", "cup", "plate"), ("pour in some", "cup", "teapot"),
    ("pour in some", "teapot", "bowl"), ("pour in some", "teapot", "cup"),
    ("dust", "brush", "bowl"), ("dust", "brush", "pan"),
    ("put out", "bowl", "bowl"), ("put out", "bowl", "plate"),
    ("skim off", "bowl", "plate"),
    ("smear", "glue_gun", "plate"),
]
LICENSE = "Apache-2.0 (generated)"
IDLE_S = 0.3
# Phase durations (s) before the seeded time scale: reach, lift, carry, return, put down, release.
_PHASES = (0.7, 0.45, 0.55, 0.55, 0.4, 0.45)


def _action_keys(action: str, rng: np.random.Generator, radius: float):
    """Keys (time s, offset in (toward target, lateral, up), tilt rad, roll rad) of the category motion.

    Offsets move the tool's leading point (lip, spout, nozzle, bristles) around its spot above the
    target; tilt dips that point toward the target; roll turns the tool about its own long axis.
    """
    deg, zero = np.deg2rad, (0.0, 0.0, 0.0)
    if action in ("pour in some", "empty"):
        tilt = deg(rng.uniform(60, 80) if action == "pour in some" else rng.uniform(85, 100))
        hold = rng.uniform(0.35, 0.5)
        shake = [(0.45 + hold / 2, zero, tilt - deg(12), 0.0)] if action == "empty" else []
        return [(0.0, zero, 0.0, 0.0), (0.45, zero, tilt, 0.0), *shake, (0.45 + hold, zero, tilt, 0.0),
                (0.9 + hold, zero, 0.0, 0.0)]
    if action == "put out":  # scoop: dip and push toward the target twice
        tilt, s = deg(rng.uniform(50, 70)), rng.uniform(0.015, 0.025)
        return [(0.0, zero, 0.0, 0.0), (0.4, (s, 0, 0), tilt, 0.0), (0.7, (-s, 0, 0), tilt - deg(15), 0.0),
                (1.0, (s, 0, 0), tilt, 0.0), (1.4, zero, 0.0, 0.0)]
    strokes = 3 if action == "skim off" else 4
    amp = {"skim off": 0.35, "smear": 0.3, "dust": 0.4}.get(action)
    if amp is None:
        raise ValueError(f"unknown action '{action}' (choose from {', '.join(ACTIONS)})")
    tilt = {"skim off": deg(rng.uniform(30, 45)), "smear": deg(rng.uniform(35, 55)), "dust": 0.0}[action]
    roll = deg(rng.uniform(8, 15)) if action == "dust" else 0.0  # flick the bristles with each stroke
    period = 0.4 if action == "skim off" else 0.3
    keys = [(0.0, zero, 0.0, 0.0)]
    for k in range(strokes):
        sign = -1 if k % 2 == 0 else 1
        keys.append((period * (k + 0.75), (0, sign * amp * radius, 0), tilt, -sign * roll))
    return [*keys, (keys[-1][0] + period, zero, 0.0, 0.0)]


def _yaw(angle: float) -> np.ndarray:
    return Rotation.from_euler("z", angle).as_matrix()


def generate_demonstration(action: str, tool_mesh_name: str, object_mesh_name: str, seed: int,
                           fps: float = 30.0) -> Demonstration:
    """One demonstration of `action` with procedural meshes (names like `bowl_2`), 3-6 s at `fps`."""
    if action not in ACTIONS:
        raise ValueError(f"unknown action '{action}' (choose from {', '.join(ACTIONS)})")
    tool_class, object_class = (parse_procedural_name(n) for n in (tool_mesh_name, object_mesh_name))
    if tool_class is None or object_class is None:
        raise ValueError(f"not procedural mesh names: '{tool_mesh_name}', '{object_mesh_name}'")
    # zlib, not hash(): the same arguments must give the same demonstration in every process.
    rng = np.random.default_rng([seed, zlib.crc32(f"{action}|{tool_mesh_name}|{object_mesh_name}".encode())])
    tool_feat, obj_feat = procedural_features(tool_mesh_name), procedural_features(object_mesh_name)
    tool_pts, obj_pts = (np.vstack(procedural_mesh(n)[1]) for n in (tool_mesh_name, object_mesh_name))

    # Placement: each object's lowest vertex on the table, far enough apart that neither the
    # tool's clearance rule nor the target's lift makes them touch before the tool is carried over.
    tool_r0, obj_r0 = _yaw(np.deg2rad(rng.uniform(-5, 5))), _yaw(np.pi + np.deg2rad(rng.uniform(-5, 5)))
    tool_xy = np.array([0.2, 0.0]) + rng.uniform(-0.02, 0.02, 2)
    obj_xy = np.array([-0.2, 0.0]) + rng.uniform(-0.02, 0.02, 2)
    obj_lift = rng.uniform(0.02, 0.03)
    obj_height = np.ptp(obj_pts[:, 2])
    min_gap = max(0.08, CLEARANCE + (obj_height + obj_lift + CLEARANCE) / CLEARANCE_SLOPE + 0.01)
    gap = (tool_xy[0] + (tool_pts @ tool_r0.T)[:, 0].min()) - (obj_xy[0] + (obj_pts @ obj_r0.T)[:, 0].max())
    shift = max(0.0, (min_gap - gap) / 2)
    tool_xy[0], obj_xy[0] = tool_xy[0] + shift, obj_xy[0] - shift
    tool_p0 = np.r_[tool_xy, -tool_pts[:, 2].min()]
    obj_p0 = np.r_[obj_xy, -obj_pts[:, 2].min()]

    scale = rng.uniform(0.85, 1.15)
    reach, lift, carry, back, down, release = (d * scale for d in _PHASES)
    keys = _action_keys(action, rng, obj_feat.radius)
    t_grasp = IDLE_S + reach
    t_lifted = t_grasp + lift
    t_over = t_lifted + carry
    t_done = t_over + keys[-1][0] * scale
    t_back = t_done + back
    t_down = t_back + down
    t_rest = t_down + release
    t = np.arange(round((t_rest + 0.1) * fps) + 1) / fps
    n = len(t)

    obj_rot = np.repeat(obj_r0[None], n, axis=0)
    obj_pos = obj_p0 + smooth_track([(t_grasp, 0.0), (t_lifted, obj_lift), (t_back, obj_lift), (t_down, 0.0)],
                                    t) * np.array([0, 0, 1.0])

    toward = (obj_xy - tool_xy) / np.linalg.norm(obj_xy - tool_xy)
    toward = np.r_[toward, 0.0]
    axis = np.cross([0.0, 0.0, 1.0], toward)  # tilting about it dips the leading point toward the target
    basis = np.stack([toward, axis, [0.0, 0.0, 1.0]], axis=1)
    anchor0 = tool_p0 + tool_r0 @ tool_feat.tip
    anchor_up = anchor0 + np.array([0, 0, rng.uniform(0.11, 0.13)])
    target = obj_p0 + obj_r0 @ obj_feat.opening + np.array([0, 0, obj_lift])
    over = target - 0.25 * obj_feat.radius * toward + np.array([0, 0, CLEARANCE])
    anchor_keys = [(t_grasp, anchor0), (t_lifted, anchor_up)]
    anchor_keys += [(t_over + u * scale, over + basis @ np.asarray(off, float)) for u, off, _, _ in keys]
    anchor_keys += [(t_back, anchor_up), (t_down, anchor0)]
    angle_keys = [(t_over + u * scale, (tilt, roll)) for u, _, tilt, roll in keys]
    anchor = smooth_track(anchor_keys, t)
    tilt, roll = smooth_track(angle_keys, t).T

    long_axis = tool_r0[:, 0]
    tool_rot = (Rotation.from_rotvec(tilt[:, None] * axis) * Rotation.from_rotvec(roll[:, None] * long_axis)
                ).as_matrix() @ tool_r0
    tool_pos = anchor - tool_rot @ tool_feat.tip
    tool_pos[:, 2] += clearance_lift(tool_mesh_name, tool_rot, tool_pos, object_mesh_name, obj_rot, obj_pos)

    times = (IDLE_S, t_grasp, t_down, t_rest)
    right = hand_motion(t, tool_rot, tool_pos, make_grasp(tool_mesh_name, "right"), times, "right",
                        REST_OFFSET_RIGHT + rng.uniform(-0.01, 0.01, 3))
    left = hand_motion(t, obj_rot, obj_pos, make_grasp(object_mesh_name, "left"), times, "left",
                       REST_OFFSET_RIGHT * np.array([-1, 1, 1]) + rng.uniform(-0.01, 0.01, 3))
    meta = {
        "action": action, "tool": tool_class[0], "object": object_class[0],
        "tool_mesh": f"procedural:{tool_mesh_name}", "object_mesh": f"procedural:{object_mesh_name}",
        "fps": float(fps), "source": "procedural",
        "sequence": f"procedural_{action.replace(' ', '_')}_{tool_mesh_name}_{object_mesh_name}_seed{seed}",
        "mirrored": {"left": False, "right": False}, "license": LICENSE,
    }
    return Demonstration(
        meta=meta, tool_pos=tool_pos, tool_quat=continuous_quats(tool_rot),
        object_pos=obj_pos, object_quat=continuous_quats(obj_rot),
        left_wrist_pos=left[0], left_wrist_quat=continuous_quats(left[1]),
        right_wrist_pos=right[0], right_wrist_quat=continuous_quats(right[1]),
        left_fingertips=left[2], right_fingertips=right[2],
        path=f"<procedural:{meta['sequence']}>",
    )


def _variant(category: str, k: int) -> str:
    k %= NUM_VARIANTS
    return category if k == 0 else f"{category}_{k}"


def generate_suite(num_per_triplet: int = 3, seed: int = 0) -> list[Demonstration]:
    """`num_per_triplet` demonstrations per triplet, cycling tool and object variants at different
    rates so each triplet sees several instances and new tool/object combinations."""
    demos = []
    for index, (action, tool, obj) in enumerate(PROCEDURAL_TRIPLETS):
        for i in range(num_per_triplet):
            tool_k, obj_k = i + index + seed, 2 * i + index + seed + 1
            if tool == obj and tool_k % NUM_VARIANTS == obj_k % NUM_VARIANTS:
                obj_k += 1
            tool_name, obj_name = _variant(tool, tool_k), _variant(obj, obj_k)
            demos.append(generate_demonstration(action, tool_name, obj_name, seed + i))
    return demos
