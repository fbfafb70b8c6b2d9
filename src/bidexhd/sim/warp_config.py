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
    cuda_graph: bool = True
    """On CUDA, capture the substeps of one control step as a CUDA graph and replay it (kernel launches dominate
    otherwise); ignored on Warp's CPU device."""
