"""Procedural tools and target objects, built as unions of convex primitives.

Because every object is assembled from convex pieces (thin wall slabs, discs, boxes, frusta), the
pieces are an exact collision decomposition: no approximate decomposition is needed and vessels keep
their open cavity. A name is `<class>` (variant 0) or `<class>_<k>`, k = 1..4; variants differ in
realistic dimensions. Object frame: metres, origin at the bounding-box centre, z up when the object
rests upright on the table; handles and grips point to +x, and every object is symmetric in y.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from functools import cache

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from bidexhd.assets.masses import REALISTIC_MASS_KG as _ALL_MASSES

PROCEDURAL_CLASSES = ("bowl", "plate", "cup", "teapot", "brush", "pan", "glue_gun", "spatula", "spoon")
VESSEL_CLASSES = ("bowl", "plate", "cup", "teapot", "pan")
NUM_VARIANTS = 5
REALISTIC_MASS_KG: dict[str, float] = {name: _ALL_MASSES[name] for name in PROCEDURAL_CLASSES}
WALL = 0.004
# Variant k sits at these fractions of each size range; two orders so that sizes do not scale together.
_F = (0.5, 0.0, 1.0, 0.25, 0.75)
_G = (0.5, 0.75, 0.25, 1.0, 0.0)
_NAME = re.compile(r"^([a-z_]+?)(?:_([1-4]))?$")


@dataclass(frozen=True)
class ProceduralFeatures:
    """Functional geometry in the object frame: what motion generation needs to know about an object."""

    category: str
    grasp: str
    """'rim' (pinch the rim), 'loop' (vertical loop handle), 'bar' (horizontal handle) or 'pistol'."""
    grasp_point: np.ndarray
    """rim: rim top on +x; loop/pistol: grip centre; bar: where the handle is held."""
    grasp_size: float
    """rim: wall thickness; loop/pistol: grip length; bar: handle width."""
    tip: np.ndarray
    """The point that leads the action: lip on -x, spout, nozzle or bristle centre."""
    opening: np.ndarray
    """Centre of the cavity opening or working surface, where things are poured or swept into."""
    radius: float
    """Outer radius of the opening (half-size of the working area for non-round objects)."""


def _box(lo, hi) -> np.ndarray:
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    return np.asarray(lo, float) + corners * (np.asarray(hi, float) - np.asarray(lo, float))


def _bar(p0, p1, width: float, thick: float) -> np.ndarray:
    """Box from p0 to p1; `width` runs horizontally across the bar (y for a vertical bar)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([0.0, 1.0, 0.0])
    up = np.cross(side, axis)
    return np.array([p + s * width / 2 * side + u * thick / 2 * up
                     for p in (p0, p1) for s in (-1, 1) for u in (-1, 1)])


def _prism(c0, c1, half0, half1) -> np.ndarray:
    """Horizontal rectangles (half sizes x, y) at c0 and c1: a sheared, tapered box with flat ends."""
    signs = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    return np.vstack([np.asarray(c, float) + signs * [h[0], h[1], 0.0]
                      for c, h in ((c0, half0), (c1, half1))])


def _frustum(c0, c1, r0: float, r1: float, n: int = 16, phase: float = 0.0) -> np.ndarray:
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    axis = (c1 - c0) / np.linalg.norm(c1 - c0)
    # Angle 0 on +x for vertical axes, so rings line up with the wall slabs of `_shell`.
    ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ axis) * axis
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    ang = phase + 2 * np.pi * np.arange(n) / n
    ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
    return np.vstack([c0 + r0 * ring, c1 + r1 * ring])


def _shell(profile, n: int, thickness: float = WALL) -> list[np.ndarray]:
    """Thin slabs of a surface of revolution about z: one per profile segment and angular sector.

    `profile` lists outer (radius, z) points bottom to top; the wall is offset toward the cavity (to
    the left of the profile direction). Anchoring the outer surface makes neighbouring tiers overlap
    on the inside, because every profile here bends toward its cavity, so the union has no cracks.
    """
    pieces = []
    ang = 2 * np.pi * np.arange(n + 1) / n
    for (r0, z0), (r1, z1) in itertools.pairwise(profile):
        d = np.array([r1 - r0, z1 - z0]) / np.hypot(r1 - r0, z1 - z0)
        inward = np.array([-d[1], d[0]]) * thickness
        section = [(r0, z0), (r1, z1), (r0 + inward[0], z0 + inward[1]), (r1 + inward[0], z1 + inward[1])]
        for a0, a1 in itertools.pairwise(ang):
            pieces.append(np.array([(r * np.cos(a), r * np.sin(a), z) for a in (a0, a1) for r, z in section]))
    return pieces


def _base(profile, thick: float, n: int) -> np.ndarray:
    """Floor disc flush with the first wall tier: full radius on the table, inside the wall band on top."""
    (r0, z0), (r1, z1) = profile[0], profile[1]
    dr_dz, d_z = (r1 - r0) / (z1 - z0), (z1 - z0) / np.hypot(r1 - r0, z1 - z0)
    return _frustum([0, 0, 0], [0, 0, thick], r0, r0 + thick * dr_dz - 0.5 * WALL / d_z, n)


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull as an outward-wound mesh; scipy directly, several times faster than trimesh's."""
    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    tri = points[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    index = np.full(len(points), -1)
    index[hull.vertices] = np.arange(len(hull.vertices))
    return trimesh.Trimesh(points[hull.vertices], index[faces], process=False)


def _lerp(lo: float, hi: float, frac: float) -> float:
    return lo + (hi - lo) * frac


def _bowl(f, g):
    rt, h = _lerp(0.06, 0.09, f), _lerp(0.05, 0.08, g)
    rb = rt * _lerp(0.45, 0.55, g)
    profile = [(rb, 0.0), (rb + 0.6 * (rt - rb), 0.45 * h), (rt, h)]
    pieces = [_base(profile, 0.005, 14), *_shell(profile, 14)]
    feats = dict(grasp="rim", grasp_point=(rt, 0, h), grasp_size=WALL, tip=(-rt, 0, h), opening=(0, 0, h),
                 radius=rt)
    return pieces, feats


def _plate(f, g):
    r, h = _lerp(0.09, 0.13, f), _lerp(0.018, 0.028, g)
    profile = [(r * _lerp(0.6, 0.7, g), 0.0), (r, h)]
    pieces = [_base(profile, 0.004, 16), *_shell(profile, 16)]
    feats = dict(grasp="rim", grasp_point=(r, 0, h), grasp_size=WALL, tip=(-r, 0, h), opening=(0, 0, h),
                 radius=r)
    return pieces, feats


def _loop_handle(radius_at, z_lo: float, z_hi: float, x_grip: float, width: float, thick: float):
    """Two horizontal arms from the wall plus a vertical grip: a handle with a finger gap."""
    arms = [_bar((radius_at(z) - WALL / 2, 0, z), (x_grip, 0, z), width, 0.008) for z in (z_lo, z_hi)]
    return [*arms, _bar((x_grip, 0, z_lo - 0.004), (x_grip, 0, z_hi + 0.004), width, thick)]


def _cup(f, g):
    rt, h = _lerp(0.035, 0.045, f), _lerp(0.08, 0.11, g)
    rb = rt * _lerp(0.85, 0.95, f)
    profile = [(rb, 0.0), (rt, h)]
    z_lo, z_hi, x_grip = 0.3 * h, 0.78 * h, rt + 0.029

    def radius_at(z):
        return rb + (rt - rb) * z / h

    pieces = [_base(profile, 0.005, 12), *_shell(profile, 12),
              *_loop_handle(radius_at, z_lo, z_hi, x_grip, 0.012, 0.010)]
    feats = dict(grasp="loop", grasp_point=(x_grip, 0, (z_lo + z_hi) / 2), grasp_size=z_hi - z_lo,
                 tip=(-rt, 0, h), opening=(0, 0, h), radius=rt)
    return pieces, feats


def _teapot(f, g):
    r, h = _lerp(0.06, 0.08, f), _lerp(0.09, 0.12, g)
    r_open, collar = 0.5 * r, 0.012
    profile = [(0.72 * r, 0.0), (r, 0.45 * h), (r_open, h)]
    # The collar turns away from the cavity, so it reaches down into the shoulder instead of chaining.
    collar_profile = [(r_open, h - 0.006), (r_open, h + collar)]

    def radius_at(z):  # outer body radius, for where the handle arms start
        if z <= 0.45 * h:
            return 0.72 * r + 0.28 * r * z / (0.45 * h)
        return r + (r_open - r) * (z - 0.45 * h) / (0.55 * h)

    # The lid is off (only its raised collar is modelled), so the pot can be poured into.
    spout0 = np.array([-0.85 * r, 0, 0.35 * h])
    spout1 = np.array([-r - 0.045, 0, 0.92 * h])
    x_grip = r + 0.03
    pieces = [_base(profile, 0.005, 9), *_shell(profile, 9), *_shell(collar_profile, 9),
              _frustum(spout0, spout1, 0.013, 0.005, 12),
              *_loop_handle(radius_at, 0.25 * h, 0.75 * h, x_grip, 0.014, 0.011)]
    feats = dict(grasp="loop", grasp_point=(x_grip, 0, 0.5 * h), grasp_size=0.5 * h, tip=spout1,
                 opening=(0, 0, h + collar), radius=r_open)
    return pieces, feats


def _brush(f, g):
    lb, wb, hb = _lerp(0.14, 0.20, f), _lerp(0.04, 0.055, g), _lerp(0.025, 0.035, g)
    lh, back = _lerp(0.09, 0.13, g), 0.012
    pieces = [_box((-lb / 2, -wb / 2, 0), (lb / 2, wb / 2, hb)),
              _box((-lb / 2 - 0.005, -wb / 2 - 0.004, hb), (lb / 2 + 0.005, wb / 2 + 0.004, hb + back)),
              _box((lb / 2 - 0.01, -0.013, hb), (lb / 2 + lh, 0.013, hb + back))]
    feats = dict(grasp="bar", grasp_point=(lb / 2 + 0.6 * lh, 0, hb + back / 2), grasp_size=0.026,
                 tip=(0, 0, 0), opening=(0, 0, 0), radius=lb / 2)
    return pieces, feats


def _pan(f, g):
    depth, width = _lerp(0.18, 0.24, g), _lerp(0.22, 0.30, f)
    back_h, lh, floor = _lerp(0.05, 0.08, f), _lerp(0.10, 0.14, g), 0.003
    x0, x1, y = -depth / 2, depth / 2, width / 2
    sides = [np.array([(x, sy * yy, z) for x, top in ((x0, 0.01), (x1, back_h)) for yy in (y - WALL, y)
                       for z in (0.0, top)]) for sy in (-1, 1)]
    pieces = [_box((x0, -y, 0), (x1, y, floor)), _box((x1 - WALL, -y, 0), (x1, y, back_h)), *sides,
              _bar((x1 - WALL, 0, 0.5 * back_h), (x1 + lh, 0, 0.5 * back_h + 0.015), 0.03, 0.012)]
    feats = dict(grasp="bar", grasp_point=(x1 + 0.6 * lh, 0, 0.5 * back_h + 0.009), grasp_size=0.03,
                 tip=(x0, 0, 0), opening=(0, 0, floor), radius=min(depth, width) / 2)
    return pieces, feats


def _glue_gun(f, g):
    lb, zg, hb, wb = _lerp(0.14, 0.19, f), _lerp(0.08, 0.105, g), _lerp(0.04, 0.045, f), 0.035
    x_rear = lb / 2 - 0.02
    grip_top = np.array([x_rear - 0.035, 0, zg + 0.01])
    nozzle = np.array([-lb / 2 - 0.035, 0, zg + 0.4 * hb])
    front = grip_top[0] - 0.0175
    pieces = [_box((-lb / 2, -wb / 2, zg), (lb / 2, wb / 2, zg + hb)),
              _frustum((-lb / 2 + 0.005, 0, nozzle[2]), nozzle, 0.009, 0.0025, 12),
              _prism((x_rear - 0.015, 0, 0), grip_top, (0.0175, 0.015), (0.0175, 0.015)),
              _box((front - 0.022, -0.006, zg - 0.03), (front - 0.004, 0.006, zg + 0.002)),
              _prism((-lb / 2 + 0.02, 0, 0), (-lb / 2 + 0.03, 0, zg + 0.002), (0.004, 0.035), (0.004, 0.01)),
              _frustum((lb / 2 - 0.01, 0, zg + hb / 2), (lb / 2 + 0.03, 0, zg + hb / 2), 0.0056, 0.0056, 10)]
    grip_mid = np.array([x_rear - 0.015 - 0.02 * 0.6, 0, 0.6 * zg])
    feats = dict(grasp="pistol", grasp_point=grip_mid, grasp_size=zg, tip=nozzle, opening=nozzle,
                 radius=0.01)
    return pieces, feats


def _spatula(f, g):
    lbl, wbl, lh = _lerp(0.08, 0.11, f), _lerp(0.06, 0.08, g), _lerp(0.11, 0.15, g)
    pieces = [_box((0, -wbl / 2, 0), (lbl, wbl / 2, 0.0025)),
              _bar((lbl - 0.01, 0, 0.0015), (lbl + 0.04, 0, 0.008), 0.018, 0.003),
              _box((lbl + 0.035, -0.012, 0), (lbl + 0.035 + lh, 0.012, 0.016))]
    feats = dict(grasp="bar", grasp_point=(lbl + 0.035 + 0.6 * lh, 0, 0.008), grasp_size=0.024,
                 tip=(lbl / 2, 0, 0.0025), opening=(lbl / 2, 0, 0.0025), radius=wbl / 2)
    return pieces, feats


def _spoon(f, g):
    a, b, c, lh = _lerp(0.022, 0.028, f), _lerp(0.016, 0.02, g), _lerp(0.008, 0.01, g), _lerp(0.1, 0.14, f)
    ang = 2 * np.pi * np.arange(16) / 16
    # Lower half of an ellipsoid with a small flat sole, so the spoon does not roll.
    rings = [(0.45, 0.0), (0.75, 0.35), (0.93, 0.68), (1.0, 1.0)]
    bowl = np.vstack([np.c_[s * a * np.cos(ang), s * b * np.sin(ang), np.full(16, zf * c)]
                      for s, zf in rings])
    p0, p1 = np.array([0.8 * a, 0, 0.9 * c]), np.array([a + lh, 0, 0.002])
    pieces = [bowl, _bar(p0, p1, 0.012, 0.004)]
    grasp = p0 + 0.6 * (p1 - p0)
    feats = dict(grasp="bar", grasp_point=grasp, grasp_size=0.012, tip=(0, 0, c), opening=(0, 0, c), radius=b)
    return pieces, feats


_BUILDERS = {"bowl": _bowl, "plate": _plate, "cup": _cup, "teapot": _teapot, "brush": _brush, "pan": _pan,
             "glue_gun": _glue_gun, "spatula": _spatula, "spoon": _spoon}


def parse_procedural_name(name: str) -> tuple[str, int] | None:
    """(class, variant) of a procedural name, or None."""
    match = _NAME.match(name)
    if not match or match.group(1) not in _BUILDERS:
        return None
    return match.group(1), int(match.group(2) or 0)


def is_procedural_name(name: str) -> bool:
    return parse_procedural_name(name) is not None


def procedural_names(category: str | None = None) -> list[str]:
    classes = PROCEDURAL_CLASSES if category is None else (category,)
    return [c if k == 0 else f"{c}_{k}" for c in classes for k in range(NUM_VARIANTS)]


@cache
def _build(name: str) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray, ProceduralFeatures]:
    parsed = parse_procedural_name(name)
    if parsed is None:
        raise KeyError(f"'{name}' is not a procedural mesh name (classes: {', '.join(PROCEDURAL_CLASSES)})")
    category, variant = parsed
    raw, feats = _BUILDERS[category](_F[variant], _G[variant])
    hulls = [_hull(np.asarray(piece, dtype=float)) for piece in raw]
    points = np.vstack([h.vertices for h in hulls])
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    for hull in hulls:
        hull.apply_translation(-centre)
    pieces = tuple(np.array(h.vertices, dtype=np.float64) for h in hulls)
    visual = trimesh.util.concatenate(hulls)
    features = ProceduralFeatures(
        category=category, grasp=feats["grasp"], grasp_size=float(feats["grasp_size"]),
        radius=float(feats["radius"]),
        **{k: np.asarray(feats[k], dtype=float) - centre for k in ("grasp_point", "tip", "opening")},
    )
    for array in (*pieces, features.grasp_point, features.tip, features.opening):
        array.setflags(write=False)  # shared through the cache
    return pieces, np.asarray(visual.vertices), np.asarray(visual.faces), features


def procedural_mesh(name: str) -> tuple[trimesh.Trimesh, list[np.ndarray], str]:
    """(visual mesh, convex pieces, category) for a procedural name; fresh copies on every call."""
    pieces, vertices, faces, features = _build(name)
    visual = trimesh.Trimesh(vertices.copy(), faces.copy(), process=False)
    return visual, [p.copy() for p in pieces], features.category


def procedural_features(name: str) -> ProceduralFeatures:
    return _build(name)[3]


def inside_any(pieces: list[np.ndarray] | tuple[np.ndarray, ...], points: np.ndarray,
               margin: float = 0.0) -> np.ndarray:
    """(K,) bool: which points lie deeper than `margin` inside at least one convex piece."""
    points = np.atleast_2d(points)
    inside = np.zeros(len(points), dtype=bool)
    for piece in pieces:
        eq = ConvexHull(piece).equations
        inside |= (points @ eq[:, :3].T + eq[:, 3]).max(axis=1) < -margin
    return inside


@cache
def boundary_samples(name: str, count: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Seeded samples of the union's outer surface with outward normals (faces shared by touching
    pieces, and faces inside other pieces, are dropped)."""
    pieces, vertices, faces, _ = _build(name)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    points, face_index = trimesh.sample.sample_surface(mesh, count, seed=0)
    normals = mesh.face_normals[face_index]
    keep = ~inside_any(pieces, points + 1e-4 * normals, margin=0.0)
    return np.asarray(points[keep]), np.asarray(normals[keep])
