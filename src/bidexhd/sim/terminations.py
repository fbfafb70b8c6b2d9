"""When an episode ends early: an object is lost, or (training only) it left its tracked path.

Written with the elementwise primitives (sim/elementwise.py): `BimanualEnv` runs these on (2N,) tensors, one row per
object, and the fused CPU kernel compiles the same code for one row.
"""

from __future__ import annotations

# the elementwise functions use only these primitives, which fused_step rebinds to scalar ones
from bidexhd.sim.elementwise import sqrt, where


def object_lost(x, y, z, table_height, fall_depth, max_distance, centre_x, centre_y):
    """The object at (x, y, z) fell more than `fall_depth` below the table top, or is farther than `max_distance`
    from the workspace centre horizontally or above the table (the public code's 0.85 m rule): without the reach
    test a flung object makes r_appro unbounded."""
    away = sqrt((x - centre_x) ** 2 + (y - centre_y) ** 2) > max_distance
    return where(z < table_height - fall_depth, True, where(away, True, z > table_height + max_distance))


def off_track(distance, limit, stage2):
    """Tracking, and the object is farther than `limit` (> 0) from its tracking target (`track_termination`)."""
    return where(stage2, distance > limit, False)
