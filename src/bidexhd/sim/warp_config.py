"""Typed settings of the MuJoCo Warp backend (`EnvConfig.warp`); kept apart so the CPU path never imports Warp."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(kw_only=True)
class WarpConfig:
    nconmax: int | None = None
    """Contacts per world (MuJoCo Warp pools nconmax × num_envs contacts for all worlds together). None: sized
    from the scene by `physics_warp.buffer_sizes`. Overflowing the pool raises `WarpBufferOverflow`."""
    njmax: int | None = None
    """Constraint rows per world (a hard per-world limit). None: sized from the scene."""
    contacts_per_pair: int = 4
    """Scene sizing: contacts one touching geom pair may produce (box and mesh pairs give up to 4 here)."""
    graph: bool = True
    """Capture one control step's substeps as a Warp graph and replay it: a CUDA graph on a GPU, Warp's CPU
    graph on its CPU device (10x faster there than launching each kernel from Python; same results to the
    bit). False: launch eagerly."""
