"""Offscreen rendering of scenes with `mujoco.Renderer` from the fixed `workspace` camera, and video files.

Headless OpenGL: MUJOCO_GL defaults to "egl" (Mesa's software EGL works without a GPU or X server);
set MUJOCO_GL=osmesa (needs libosmesa6) or glfw yourself to override. Debian packages for EGL:
    libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri libgbm1
(`apt-get install -y --no-install-recommends libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri libgbm1`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import mujoco
import numpy as np

from bidexhd.sim.scene import Scene
from bidexhd.sim.scene_parts import CAMERA


def _select_gl() -> None:
    """Default to EGL when the user chose nothing. mujoco picks its GL backend when first imported
    (GLFW when MUJOCO_GL is unset, which fails without a display), usually before this module is, so
    swap in the EGL context class the Renderer looks up at construction."""
    if os.environ.get("MUJOCO_GL"):
        return
    os.environ["MUJOCO_GL"] = "egl"
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "GLContext", None) is None or gl_context.GLContext.__module__ == "mujoco.glfw":
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext


_select_gl()


def render_frames(scene: Scene, qpos_sequence: Iterable[np.ndarray] | np.ndarray, width: int = 640,
                  height: int = 480, camera: str = CAMERA) -> np.ndarray:
    """RGB frames (T, H, W, 3) uint8 of the scene at each qpos (kinematics only, no stepping)."""
    model = scene.model
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(f"{width}x{height} exceeds the offscreen buffer "
                         f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for qpos in np.atleast_2d(np.asarray(qpos_sequence, dtype=float)):
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)  # poses only: no collision or dynamics needed to draw
            mujoco.mj_comPos(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render())
    return np.stack(frames) if frames else np.zeros((0, height, width, 3), dtype=np.uint8)


def write_video(frames: np.ndarray, path: str | Path, fps: float = 25.0) -> Path:
    """Write frames (T, H, W, 3) as MP4 (H.264 via imageio-ffmpeg) or GIF, chosen by the file suffix."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = np.asarray(frames, dtype=np.uint8)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        imageio.mimsave(path, list(frames), duration=1000.0 / fps, loop=0)
    elif suffix == ".mp4":
        # H.264 in yuv420p needs even sizes; macro_block_size=2 pads instead of resizing to multiples of 16.
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=2, pixelformat="yuv420p") as writer:
            for frame in frames:
                writer.append_data(frame)
    else:
        raise ValueError(f"{path}: unsupported video suffix {path.suffix!r} (use .mp4 or .gif)")
    return path
