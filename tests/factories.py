"""Small synthetic demonstrations for unit tests."""

from __future__ import annotations

import numpy as np

from bidexhd.demonstrations.format import Demonstration


def make_demo(num_frames: int = 60, fps: float = 30.0, lift_start: int = 20, seed: int = 0,
              tool_mesh: str = "grab:cubesmall", object_mesh: str = "grab:cup") -> Demonstration:
    """Hands reach two resting objects; from `lift_start` the tool rises 10 cm and moves toward the object."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)
    progress = np.clip((t - lift_start) / max(1, num_frames - lift_start - 10), 0.0, 1.0)[:, None]
    tool = np.array([0.15, 0.0, 0.03]) + progress * np.array([-0.05, 0.0, 0.10])
    obj = np.repeat(np.array([[-0.15, 0.0, 0.05]]), num_frames, axis=0)
    identity = np.repeat(np.array([[1.0, 0.0, 0.0, 0.0]]), num_frames, axis=0)
    tips = np.array([[0.0, 0.03, 0.0], [0.03, 0.0, 0.01], [0.03, 0.0, 0.0], [0.03, 0.0, -0.01]])
    right_wrist = tool + np.array([0.07, 0.0, 0.02])
    left_wrist = obj + np.array([-0.07, 0.0, 0.02])
    meta = {"action": "pour", "tool": "cubesmall", "object": "cup", "tool_mesh": tool_mesh,
            "object_mesh": object_mesh, "fps": fps, "source": "synthetic", "sequence": f"synthetic_{seed}",
            "mirrored": {"left": False, "right": False}, "license": "CC0 (generated in tests)"}
    return Demonstration(
        meta=meta, tool_pos=tool + rng.normal(0, 1e-4, tool.shape), tool_quat=identity.copy(),
        object_pos=obj, object_quat=identity.copy(), left_wrist_pos=left_wrist, left_wrist_quat=identity.copy(),
        right_wrist_pos=right_wrist, right_wrist_quat=identity.copy(),
        left_fingertips=left_wrist[:, None] + tips * np.array([-1, 1, 1]), right_fingertips=right_wrist[:, None] - tips,
    )
