"""A recorded rollout (`algorithms/rollout.py`) as a captioned video: no simulation, only kinematics and drawing.

The free camera frames both hands, both objects and the reference trajectory over the whole episode. Markers:
the tracked segment of each object (small spheres, object blue, tool orange) and the current reference pose
(x̂_0 in stage 1, the tracked target in stage 2; larger, green once in stage 2). The caption (task, split, policy,
the episode's r1/r2) is burned into the top of every frame and returned for the report's figure caption too.
MP4 (H.264) when the file asks for it and ffmpeg can write it, else a GIF next to it; a PNG poster always.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bidexhd.algorithms.rollout import Recording
from bidexhd.report.cells import SPLIT_NAMES
from bidexhd.tasks.taskset import TaskSet

ROLE_COLOURS = np.array([[0.2, 0.45, 0.95, 0.35], [0.95, 0.55, 0.1, 0.35]])
"""Per side (left: object, right: tool), the tracked path's colour."""
STAGE2_COLOUR = np.array([0.1, 0.8, 0.2, 0.9])
PATH_MARKERS = 24
"""Spheres per object path: enough to read its shape, few enough to draw quickly."""


@dataclass(frozen=True)
class RolloutVideo:
    path: Path
    """The MP4, or the GIF written instead."""
    poster: Path
    """A PNG still of the episode's middle frame."""
    caption: str
    frames: int


def rollout_caption(recording: Recording, episode: int = 0) -> str:
    m = recording.manifest
    metrics = m["episode_metrics"][episode]
    if metrics:
        eps = max(m["thresholds"])
        result = f"r1 = {metrics[f'r1@{eps:g}']:.2f}, r2 = {metrics[f'r2@{eps:g}']:.2f} (eps {eps:g})"
    else:
        result = "episode not finished within the recorded steps"
    return f"{m['task_id']} · {SPLIT_NAMES.get(m['split'], m['split'])} · {m['policy']} · {result}"


def render_rollout(recording: Recording, taskset: TaskSet, out: str | Path, *, episode: int = 0, width: int = 480,
                   height: int = 360, max_frames: int = 150, taskset_path: str | Path = "") -> RolloutVideo:
    from bidexhd.sim.render import Markers, framing_camera, render_frames
    from bidexhd.sim.scene import build_scenes
    from bidexhd.sim.wrist_chart import with_charts

    if not 0 <= episode < recording.episodes:
        raise ValueError(f"episode {episode} is not in the rollout's {recording.episodes} episodes")
    task = recording.check_taskset(taskset, taskset_path or recording.manifest["taskset"])
    scene = build_scenes(taskset, recording.scene_config(), [task])[0]
    scene = replace(scene, model=with_charts(scene.model, recording.wrist_chart()))  # the hinges the env ran on
    scene.model.vis.quality.offsamples = 0  # no multisampling: half the software-rendering time
    length = int(recording.arrays["lengths"][episode])
    chosen = np.unique(np.linspace(0, length - 1, min(max_frames, length)).round().astype(int))
    qpos = recording.arrays["qpos"][episode, chosen]
    paths = [task.tracked(f"{role}_pos") for role in ("object", "tool")]
    paths = [p[np.linspace(0, len(p) - 1, min(PATH_MARKERS, len(p))).round().astype(int)] for p in paths]
    path_points = np.concatenate(paths)
    path_rgba = np.concatenate([np.repeat(ROLE_COLOURS[i:i + 1], len(p), 0) for i, p in enumerate(paths)])
    markers = []
    for t in chosen:
        current = recording.arrays["reference_pos"][episode, t]
        rgba = np.repeat([STAGE2_COLOUR], 2, 0) if recording.arrays["stage2"][episode, t] else ROLE_COLOURS.copy()
        rgba[:, 3] = 0.9
        markers += [Markers(np.concatenate([path_points, current]), np.concatenate([path_rgba, rgba]), 0.008)]
    camera = framing_camera(scene, qpos, extra_points=path_points, aspect=width / height)
    caption = rollout_caption(recording, episode)
    images = burn_caption(render_frames(scene, qpos, width, height, camera=camera, markers=markers), caption)
    fps = recording.manifest["fps"] * len(chosen) / length  # real time, whatever the subsampling
    out = Path(out)
    poster = _write_poster(images[len(images) // 2], out.with_suffix(".png"))
    return RolloutVideo(write_playable(images, out, fps), poster, caption, len(images))


def write_playable(images: np.ndarray, out: Path, fps: float) -> Path:
    """`out` as asked; an MP4 that ffmpeg cannot write (no encoder) becomes a GIF beside it, with a warning."""
    from bidexhd.sim.render import write_video

    try:
        return write_video(images, out, fps=fps)
    except (OSError, RuntimeError) as error:
        if out.suffix.lower() != ".mp4":
            raise
        print(f"warning: {out}: MP4 not written ({error}); writing a GIF instead")
        return write_video(images, out.with_suffix(".gif"), fps=fps)


def burn_caption(images: np.ndarray, caption: str) -> np.ndarray:
    """The caption in white on a dark strip across the top of every frame."""
    from PIL import Image, ImageDraw, ImageFont

    height = max(14, images.shape[2] // 32)
    font = ImageFont.load_default(size=height)
    out = []
    for frame in images:
        image = Image.fromarray(frame)
        draw = ImageDraw.Draw(image)
        draw.rectangle((0, 0, image.width, int(height * 1.5)), fill=(20, 20, 20))
        draw.text((4, height // 4), caption, fill=(255, 255, 255), font=font)
        out.append(np.asarray(image))
    return np.stack(out)


def _write_poster(frame: np.ndarray, path: Path) -> Path:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame).save(path)
    return path
