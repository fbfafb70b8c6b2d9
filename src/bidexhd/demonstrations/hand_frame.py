"""The hand frame stored as `*_wrist_quat`, defined from keypoints so every source agrees.

x points from the wrist to the middle-finger knuckle, z is the palm normal pointing out of the
palm (palmar side), y = z × x. Building it from keypoints (not from each source's own wrist joint
convention) is what makes MANO, MyoHand and procedural demonstrations interchangeable.
"""

from __future__ import annotations

import numpy as np

from bidexhd.utils.rotations import frame_from_axes, matrix_to_quat

# MANO joint order (manopth): 0 wrist, 1-4 thumb, 5-8 index, 9-12 middle, 13-16 ring, 17-20 little.
MANO_WRIST, MANO_INDEX_MCP, MANO_MIDDLE_MCP, MANO_LITTLE_MCP = 0, 5, 9, 17
MANO_FINGERTIPS = (4, 8, 12, 16)


def hand_frame_from_keypoints(
    wrist: np.ndarray, index_mcp: np.ndarray, middle_mcp: np.ndarray, little_mcp: np.ndarray, side: str
) -> np.ndarray:
    """Quaternions (..., 4) of the hand frame for arrays of keypoints (..., 3)."""
    index_dir = index_mcp - wrist
    little_dir = little_mcp - wrist
    normal = np.cross(index_dir, little_dir) if side == "right" else np.cross(little_dir, index_dir)
    return matrix_to_quat(frame_from_axes(middle_mcp - wrist, normal))


def hand_frame_from_mano_joints(joints21: np.ndarray, side: str) -> np.ndarray:
    return hand_frame_from_keypoints(
        joints21[..., MANO_WRIST, :],
        joints21[..., MANO_INDEX_MCP, :],
        joints21[..., MANO_MIDDLE_MCP, :],
        joints21[..., MANO_LITTLE_MCP, :],
        side,
    )
