"""Procedural meshes: convex-piece construction, object frame, cavities, masses, registry ids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from bidexhd.assets.procedural_meshes import (
    PROCEDURAL_CLASSES,
    REALISTIC_MASS_KG,
    VESSEL_CLASSES,
    is_procedural_name,
    procedural_features,
    procedural_mesh,
    procedural_names,
)
from bidexhd.assets.registry import AssetRegistry

ALL_NAMES = procedural_names()


def _inside(pieces, points):
    points = np.atleast_2d(points)
    hit = np.zeros(len(points), dtype=bool)
    for piece in pieces:
        eq = ConvexHull(piece).equations
        hit |= (points @ eq[:, :3].T + eq[:, 3]).max(axis=1) < -1e-9
    return hit


def test_names():
    assert len(ALL_NAMES) == 5 * len(PROCEDURAL_CLASSES)
    for name in ("bowl", "bowl_4", "glue_gun", "glue_gun_2", "pan_1", "spoon_3"):
        assert is_procedural_name(name)
    for name in ("bowl_0", "bowl_5", "mug", "glue", "glue_gun_", "", "Bowl", "bowl_1_2"):
        assert not is_procedural_name(name)
    with pytest.raises(KeyError):
        procedural_mesh("mug")


@pytest.mark.parametrize("name", ALL_NAMES)
def test_pieces_are_the_convex_decomposition_of_the_visual(name):
    visual, pieces, category = procedural_mesh(name)
    assert category == name.rstrip("_1234")
    assert isinstance(visual, trimesh.Trimesh)
    assert 1 <= len(pieces) <= 32
    total = 0.0
    for piece in pieces:
        assert piece.shape[1] == 3 and 4 <= len(piece) <= 64
        hull = trimesh.convex.convex_hull(piece)
        # Every vertex is a hull vertex: the piece is exactly convex, with nothing hidden inside.
        assert len(hull.vertices) == len(piece)
        assert hull.is_watertight and hull.volume > 1e-8
        total += hull.volume
    assert visual.is_winding_consistent
    assert visual.volume == pytest.approx(total, rel=1e-6)
    assert np.allclose(visual.vertices.min(axis=0), np.vstack(pieces).min(axis=0))


@pytest.mark.parametrize("name", ALL_NAMES)
def test_object_frame_is_bbox_centred_and_the_object_stands_stably(name):
    visual, pieces, _ = procedural_mesh(name)
    lo, hi = visual.bounds
    assert np.allclose((lo + hi) / 2, 0.0, atol=1e-9)
    assert 0.05 < (hi - lo).max() < 0.45
    # Upright on the table: the centre of mass lies above the footprint of the lowest vertices.
    hulls = [trimesh.convex.convex_hull(p) for p in pieces]
    volumes = np.array([h.volume for h in hulls])
    com = sum(h.center_mass * v for h, v in zip(hulls, volumes, strict=True)) / volumes.sum()
    footprint = visual.vertices[visual.vertices[:, 2] < lo[2] + 1e-3, :2]
    eq = ConvexHull(footprint).equations
    assert (eq[:, :2] @ com[:2] + eq[:, 2]).max() < -0.003


def test_variants_have_realistic_distinct_sizes():
    bowl_diameters = [procedural_mesh(n)[0].extents[0] for n in procedural_names("bowl")]
    assert min(bowl_diameters) == pytest.approx(0.12, abs=1e-3)
    assert max(bowl_diameters) == pytest.approx(0.18, abs=1e-3)
    for category in PROCEDURAL_CLASSES:
        extents = {tuple(np.round(procedural_mesh(n)[0].extents, 4)) for n in procedural_names(category)}
        assert len(extents) == 5, category
    assert 0.18 <= procedural_mesh("plate_1")[0].extents[0] <= 0.26
    assert 0.07 <= procedural_mesh("cup")[0].extents[1] <= 0.09


@pytest.mark.parametrize("name", [n for c in VESSEL_CLASSES for n in procedural_names(c)])
def test_vessels_have_a_floor_and_an_open_cavity(name):
    visual, pieces, _ = procedural_mesh(name)
    centre = procedural_features(name).opening[:2]
    lo, hi = visual.bounds
    assert _inside(pieces, np.r_[centre, lo[2] + 1e-3]).all()  # the floor
    # A vertical ray from just above the floor up past the top meets nothing: open and hollow.
    ray = np.c_[np.tile(centre, (60, 1)), np.linspace(lo[2] + 0.008, hi[2] + 0.01, 60)]
    assert not _inside(pieces, ray).any()


def test_cup_and_teapot_handles_leave_room_for_fingers():
    for name in ("cup", "cup_3", "teapot", "teapot_2"):
        features = procedural_features(name)
        _, pieces, _ = procedural_mesh(name)
        gap = features.grasp_point + np.array([[-dx, 0, 0] for dx in np.linspace(0.01, 0.02, 5)])
        assert not _inside(pieces, gap).any(), name


def test_copies_are_independent():
    visual, pieces, _ = procedural_mesh("bowl_1")
    visual.apply_translation([1.0, 0, 0])
    pieces[0][:] = 0
    again, pieces_again, _ = procedural_mesh("bowl_1")
    assert abs(again.bounds.mean(axis=0)).max() < 1e-9 and np.abs(pieces_again[0]).max() > 0


def test_masses_and_registry():
    registry = AssetRegistry()
    for category in PROCEDURAL_CLASSES:
        assert 0.01 < REALISTIC_MASS_KG[category] < 2.0
    assert REALISTIC_MASS_KG["teapot"] > REALISTIC_MASS_KG["cup"] > REALISTIC_MASS_KG["spoon"]
    assert registry.can_resolve("procedural:glue_gun_3") and not registry.can_resolve("procedural:mug")
    asset = registry.load("procedural:pan_2@mirrored")
    assert asset.category == "pan" and len(asset.convex_pieces) == len(procedural_mesh("pan_2")[1])
