"""Offscreen rendering of scenes with `mujoco.Renderer` from the fixed `workspace` camera, and video files.

Headless OpenGL: MUJOCO_GL defaults to "egl" (Mesa's software EGL works without a GPU or X server);
set MUJOCO_GL=osmesa (needs libosmesa6) or glfw yourself to override. Debian packages for EGL:
    libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri libgbm1
(`apt-get install -y --no-install-recommends libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri libgbm1`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Markers:
    """Spheres drawn into one frame that are not part of the model (reference poses, targets)."""

    positions: np.ndarray
    """(M, 3) world positions."""
    rgba: np.ndarray
    """(M, 4) colours in [0, 1]."""
    radius: float = 0.012
    """Sphere radius (m)."""


def render_frames(scene: Scene, qpos_sequence: Iterable[np.ndarray] | np.ndarray, width: int = 640,
                  height: int = 480, camera: str | mujoco.MjvCamera = CAMERA,
                  markers: Sequence[Markers] | None = None) -> np.ndarray:
    """RGB frames (T, H, W, 3) uint8 of the scene at each qpos (kinematics only, no stepping), from a named
    camera or a free one (`framing_camera`), with `markers[t]` drawn into frame t."""
    model = scene.model
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(f"{width}x{height} exceeds the offscreen buffer "
                         f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for t, qpos in enumerate(np.atleast_2d(np.asarray(qpos_sequence, dtype=float))):
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)  # poses only: no collision or dynamics needed to draw
            mujoco.mj_comPos(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=camera)
            if markers is not None:
                _add_spheres(renderer.scene, markers[t])
            frames.append(renderer.render())
    return np.stack(frames) if frames else np.zeros((0, height, width, 3), dtype=np.uint8)


def _add_spheres(scene: mujoco.MjvScene, markers: Markers) -> None:
    size, rotation = np.array([markers.radius, 0.0, 0.0]), np.eye(3).reshape(-1)
    for position, rgba in zip(markers.positions, markers.rgba, strict=True):
        if scene.ngeom >= scene.maxgeom:
            return  # the scene's geom buffer is full: fewer markers rather than a crash
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, size,
                            np.asarray(position, dtype=float), rotation, np.asarray(rgba, dtype=np.float32))
        scene.ngeom += 1


def framing_camera(scene: Scene, qpos_sequence: np.ndarray, extra_points: np.ndarray | None = None,
                   aspect: float = 4 / 3, azimuth: float = 90.0, elevation: float = -40.0,
                   margin: float = 1.1) -> mujoco.MjvCamera:
    """A free camera from behind the hands (azimuth 90: looking along +y) whose view holds every geom not
    on the world body (both hands, both objects) at every given qpos, and `extra_points` (N, 3), in an image
    of width / height `aspect`."""
    model, data = scene.model, mujoco.MjData(scene.model)
    drawn = np.flatnonzero(model.geom_bodyid != 0)  # geoms of the hands and objects (the world holds the table)
    points = [] if extra_points is None else [np.asarray(extra_points, dtype=float).reshape(-1, 3)]
    for qpos in np.atleast_2d(qpos_sequence):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        points.append(data.geom_xpos[drawn].copy())
    cloud = np.concatenate(points)
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    extent = high - low
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (low + high) / 2
    # screen axes from behind the hands: x across, y and z seen foreshortened by the elevation
    tilt = np.radians(elevation)
    half_across = extent[0] / 2
    half_up = np.hypot(extent[1] * np.sin(tilt), extent[2] * np.cos(tilt)) / 2
    tan_up = np.tan(np.radians(model.vis.global_.fovy) / 2)
    depth = np.hypot(extent[1] * np.cos(tilt), extent[2] * np.sin(tilt)) / 2
    camera.distance = margin * max(half_across / (tan_up * aspect), half_up / tan_up, 0.1) + depth
    camera.azimuth, camera.elevation = azimuth, elevation
    return camera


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
