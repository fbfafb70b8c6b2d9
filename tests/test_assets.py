import numpy as np
import pytest
import trimesh

from bidexhd.assets.convex import decompose
from bidexhd.assets.masses import REALISTIC_MASS_KG, realistic_mass
from bidexhd.assets.registry import AssetRegistry, UnknownMeshError, parse_mesh_id


def test_mesh_ids():
    assert parse_mesh_id("grab:mug@mirrored") == ("grab", "mug", True)
    assert parse_mesh_id("taco:017") == ("taco", "017", False)
    with pytest.raises(UnknownMeshError, match="is not"):
        parse_mesh_id("mug")


def test_grab_meshes_come_from_the_wheel_with_their_hulls(registry):
    asset = registry.load("grab:knife")
    assert asset.category == "knife" and len(asset.convex_pieces) == 2
    assert 0.2 < asset.visual.extents.max() < 0.25  # 22 cm knife
    mirrored = registry.load("grab:knife@mirrored")
    np.testing.assert_allclose(mirrored.visual.vertices[:, 0], -asset.visual.vertices[:, 0])
    assert mirrored.visual.volume == pytest.approx(asset.visual.volume, rel=1e-6)  # winding flipped too
    assert registry.load("grab:cubesmall").category == "cube"


def test_unresolvable_ids(tmp_path):
    registry = AssetRegistry(taco_root=tmp_path)
    assert not registry.can_resolve("taco:999")
    assert not registry.can_resolve("grab:unicorn")
    assert not AssetRegistry(taco_root=None).can_resolve("taco:001") or AssetRegistry().taco_root
    with pytest.raises(UnknownMeshError, match="cannot be resolved"):
        registry.load("taco:999")
    mesh_file = tmp_path / "thing.obj"
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(mesh_file)
    assert registry.load(f"file:{mesh_file}").visual.extents.max() == pytest.approx(0.1)


def test_coacd_decomposes_a_non_convex_mesh_and_caches_it():
    ring = trimesh.creation.annulus(r_min=0.03, r_max=0.05, height=0.02, sections=24)
    pieces, cached = decompose(ring, threshold=0.05, max_pieces=16)
    assert not cached and 2 <= len(pieces) <= 16
    hull_volume = sum(trimesh.convex.convex_hull(p).volume for p in pieces)
    assert hull_volume < 1.5 * ring.volume  # pieces follow the hole instead of filling it
    again, cached = decompose(ring, threshold=0.05, max_pieces=16)
    assert cached and all(np.array_equal(a, b) for a, b in zip(pieces, again, strict=True))


def test_masses_are_realistic_not_volume_based(registry):
    cup = registry.load("grab:cup")
    assert realistic_mass("cup", cup.convex_pieces) == (REALISTIC_MASS_KG["cup"], "table")
    mass, rule = realistic_mass("cube", registry.load("grab:cubesmall").convex_pieces)
    assert rule.startswith("density") and 0.02 <= mass <= 1.5
