"""Realistic object masses.

Mesh volume times a density is far too heavy for vessels (a cup's hulls hold 2.5x the volume of its
walls), so known object classes get a measured real-world mass; anything else gets a density-based
estimate from its convex pieces, clipped to a hand-liftable range.
"""

from __future__ import annotations

import numpy as np
import trimesh

# Typical real objects (kg). GRAB/ContactDB household items and the procedural classes.
REALISTIC_MASS_KG: dict[str, float] = {
    "bowl": 0.30, "plate": 0.35, "cup": 0.15, "mug": 0.30, "wineglass": 0.15, "teapot": 0.60,
    "waterbottle": 0.30, "knife": 0.08, "hammer": 0.34, "toothbrush": 0.02, "toothpaste": 0.10,
    "scissors": 0.08, "stapler": 0.20, "stamp": 0.15, "flashlight": 0.15, "mouse": 0.10, "phone": 0.17,
    "camera": 0.40, "alarmclock": 0.25, "watch": 0.05, "headphones": 0.25, "binoculars": 0.40,
    "eyeglasses": 0.03, "gamecontroller": 0.20, "lightbulb": 0.05, "duck": 0.10, "elephant": 0.15,
    "stanfordbunny": 0.15, "airplane": 0.10, "train": 0.20, "piggybank": 0.30, "apple": 0.18,
    "banana": 0.12, "hand": 0.20, "flute": 0.30, "brush": 0.08, "pan": 0.25, "glue_gun": 0.20,
    "spatula": 0.06, "spoon": 0.04,
}
# Solid primitives (cube, sphere, ...) are wooden toy shapes in GRAB.
DENSITY_KG_M3 = 600.0
MASS_RANGE_KG = (0.02, 1.5)


def realistic_mass(category: str, convex_pieces: list[np.ndarray]) -> tuple[float, str]:
    """(mass, rule) where rule says which of the two estimates was used."""
    if category in REALISTIC_MASS_KG:
        return REALISTIC_MASS_KG[category], "table"
    volume = sum(trimesh.convex.convex_hull(p).volume for p in convex_pieces)
    mass = float(np.clip(volume * DENSITY_KG_M3, *MASS_RANGE_KG))
    return mass, f"density {DENSITY_KG_M3:.0f} kg/m3"
