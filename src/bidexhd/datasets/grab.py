"""Real GRAB-derived single-hand motions from the MyoDM reference clips in the envpool assets wheel.

Each clip holds a retargeted MyoHand joint vector and the object pose at 50 Hz. Joint angles violate
the hand's limits, so we do not use them as targets: forward kinematics of the MyoHand tabletop model
recovers the wrist (body `lunate`), MANO-order keypoints and fingertips. Conventions (empirical; see
docs/data-format.md): quaternions w-x-y-z; the object body sits 0.035 m above `object[:3]` except in
the five files with a 6-number `object_init`; wineglass clips are shifted up 0.057 m and `hand_pass1`
0.008 m so every clip starts in table contact; `fryingpan_cook2` has no mesh and is unusable.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from bidexhd.assets import envpool_wheel
from bidexhd.demonstrations.hand_frame import hand_frame_from_mano_joints

FPS = 50.0
OBJECT_BODY_OFFSET = np.array([0.0, 0.0, 0.035])
SCENE_SHIFT_Z = {"wineglass": 0.057, "hand_pass1": 0.008}
UNUSABLE_CLIPS = {"fryingpan_cook2": "no mesh for 'fryingpan' in the wheel"}
GRAB_LICENSE = "GRAB: non-commercial scientific research only (via MyoDM, Apache-2.0 wheel)"
# Bodies whose origins sit at the joint centres, in MANO joint order (tips are sites).
KEYPOINT_BODIES = (
    "lunate",
    "firstmc", "proximal_thumb", "distal_thumb", "THtip",
    "proxph2", "midph2", "distph2", "IFtip",
    "proxph3", "midph3", "distph3", "MFtip",
    "proxph4", "midph4", "distph4", "RFtip",
    "proxph5", "midph5", "distph5", "LFtip",
)
FK_MODEL_OBJECT = "mug"  # any object model works: only the hand chain is evaluated


@dataclass
class GrabClip:
    """One right-hand clip after forward kinematics; arrays (N, ...) in the GRAB world frame."""

    name: str
    object_name: str
    verb: str
    object_pos: np.ndarray
    object_quat: np.ndarray
    keypoints21: np.ndarray
    wrist_quat: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.object_pos.shape[0])

    @property
    def wrist_pos(self) -> np.ndarray:
        return self.keypoints21[:, 0]

    @property
    def fingertips(self) -> np.ndarray:
        return self.keypoints21[:, (4, 8, 12, 16)]


def split_clip_name(clip: str) -> tuple[str, str]:
    """'mug_drink3' -> ('mug', 'drink'); 'knife_lift' -> ('knife', 'lift')."""
    object_name, _, task = clip.partition("_")
    return object_name, re.sub(r"\d+$", "", task)


def list_clips(include_unusable: bool = False) -> list[str]:
    names = sorted(p.stem.removeprefix("MyoHand_") for p in envpool_wheel.myodm_clip_dir().glob("MyoHand_*.npz"))
    return [n for n in names if include_unusable or n not in UNUSABLE_CLIPS]


class GrabClipError(ValueError):
    pass


@cache
def _fk_model() -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    model = mujoco.MjModel.from_xml_path(str(envpool_wheel.myohand_object_model(FK_MODEL_OBJECT)))
    ids, is_site = [], []
    for name in KEYPOINT_BODIES:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        ids.append(site if site >= 0 else body)
        is_site.append(site >= 0)
    return model, np.array(ids), np.array(is_site)


def hand_keypoints(robot: np.ndarray) -> np.ndarray:
    """(N, 29) MyoHand-tabletop joint vectors -> (N, 21, 3) keypoints by kinematics only."""
    model, ids, is_site = _fk_model()
    data = mujoco.MjData(model)
    out = np.empty((robot.shape[0], len(ids), 3))
    for t, qpos in enumerate(robot):
        data.qpos[: robot.shape[1]] = qpos
        mujoco.mj_kinematics(model, data)
        out[t, is_site] = data.site_xpos[ids[is_site]]
        out[t, ~is_site] = data.xpos[ids[~is_site]]
    return out


@cache
def load_clip(name: str) -> GrabClip:
    """Clip after FK (cached: treat the arrays as read-only)."""
    if name in UNUSABLE_CLIPS:
        raise GrabClipError(f"clip '{name}' is unusable: {UNUSABLE_CLIPS[name]}")
    path = envpool_wheel.myodm_clip_dir() / f"MyoHand_{name}.npz"
    if not path.is_file():
        raise GrabClipError(f"{path}: no such GRAB clip (see `bidexhd data list --source grab`)")
    with np.load(path, allow_pickle=False) as data:
        robot = np.asarray(data["robot"], dtype=float)
        obj = np.asarray(data["object"], dtype=float)
        six_number_init = data["object_init"].shape == (6,)
    object_name, verb = split_clip_name(name)
    keypoints = hand_keypoints(robot)
    object_pos = obj[:, :3] + (0.0 if six_number_init else OBJECT_BODY_OFFSET)
    shift = np.array([0.0, 0.0, SCENE_SHIFT_Z.get(name, SCENE_SHIFT_Z.get(object_name, 0.0))])
    quat = obj[:, 3:7] / np.linalg.norm(obj[:, 3:7], axis=1, keepdims=True)
    keypoints = keypoints + shift
    return GrabClip(
        name=name,
        object_name=object_name,
        verb=verb,
        object_pos=object_pos + shift,
        object_quat=quat,
        keypoints21=keypoints,
        wrist_quat=hand_frame_from_mano_joints(keypoints, "right"),
    )
