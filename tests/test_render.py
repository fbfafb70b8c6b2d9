"""Offscreen rendering of a scene and video files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bidexhd.tasks.object_assets import ObjectAsset


def box_asset(name: str, extents=(0.06, 0.06, 0.08)) -> ObjectAsset:
    mesh = trimesh.creation.box(extents=extents)
    points = np.asarray(mesh.vertices)  # rendering needs no real surface samples
    return ObjectAsset(mesh_id=f"test:{name}", category="box", mass=0.2, mass_rule="test",
                       convex_pieces=[np.asarray(mesh.vertices)], decomposition="test",
                       visual_vertices=np.asarray(mesh.vertices, dtype=np.float32),
                       visual_faces=np.asarray(mesh.faces, dtype=np.int32),
                       surface_points=points.astype(np.float32), grasp_samples=points)


@pytest.fixture(scope="module")
def scene():
    from bidexhd.sim.scene import build_scene

    return build_scene(box_asset("tool"), box_asset("object", (0.05, 0.08, 0.05)))


def test_frame_is_not_blank(scene):
    from bidexhd.sim.render import render_frames

    frames = render_frames(scene, [scene.initial_qpos], width=64, height=48)
    assert frames.shape == (1, 48, 64, 3) and frames.dtype == np.uint8
    assert frames[0].astype(float).var() > 100.0


def test_frames_follow_qpos_and_videos_are_written(scene, tmp_path):
    from bidexhd.sim.render import render_frames, write_video

    lifted = scene.initial_qpos.copy()
    lifted[scene.right.object_qpos_adr + 2] += 0.2  # the tool 20 cm up
    frames = render_frames(scene, np.stack([scene.initial_qpos, lifted]), width=64, height=48)
    assert np.abs(frames[0].astype(int) - frames[1]).sum() > 0
    for suffix in (".mp4", ".gif"):
        path = write_video(np.repeat(frames, 3, axis=0), tmp_path / f"clip{suffix}", fps=10)
        assert path.stat().st_size > 100
    with pytest.raises(ValueError, match="suffix"):
        write_video(frames, tmp_path / "clip.avi")
