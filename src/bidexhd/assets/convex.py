"""Convex decomposition with CoACD, cached on disk by mesh content and parameters."""

from __future__ import annotations

import logging

import numpy as np
import trimesh

from bidexhd.utils.cache import atomic_savez, cache_dir, digest

CACHE_VERSION = 1


def decompose(mesh: trimesh.Trimesh, threshold: float = 0.05, max_pieces: int = 32, seed: int = 0,
              max_vertices: int = 64) -> tuple[list[np.ndarray], bool]:
    """Vertex arrays of convex pieces, and whether they came from the cache."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    params = {"threshold": threshold, "max_pieces": max_pieces, "seed": seed, "max_vertices": max_vertices,
              "version": CACHE_VERSION}
    path = cache_dir("coacd") / f"{digest(vertices, faces, params)}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as data:
            return [data[f"piece_{i}"] for i in range(int(data["count"]))], True
    import coacd

    coacd.set_log_level("error")
    logging.getLogger("coacd").setLevel(logging.ERROR)
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), threshold=threshold, max_convex_hull=max_pieces,
                            max_ch_vertex=max_vertices, seed=seed)
    pieces = [np.asarray(v, dtype=np.float64) for v, _ in parts]
    atomic_savez(path, count=np.array(len(pieces)), **{f"piece_{i}": p for i, p in enumerate(pieces)})
    return pieces, False
