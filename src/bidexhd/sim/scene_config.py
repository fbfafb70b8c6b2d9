"""The scene's settings: embodiment, colliders, layout, physics step and solver, friction.

Its own module so that `scene` and `scene_parts` both read it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(kw_only=True)
class SceneConfig:
    embodiment: str = "floating"
    """"floating": each hand on a 6-DoF virtual wrist (3 slides + 3 hinges); "arm": on an RM65 arm."""
    hand_colliders: str = "primitive"
    """"primitive": Menagerie boxes plus capsules for the tips; "mesh": the visual meshes collide."""
    table_height: float = 0.7
    """Table top height (m); the task set's trajectories assume the same value."""
    object_separation: float = 0.4
    """x distance between tool and object at the start (m), tool on the right (paper: 0.4)."""
    object_distance: float = 0.5
    """y of the tool and the object at the start: distance from the robot bases (paper: 0.5)."""
    base_separation: float = 0.68
    """x distance between the two arm bases (paper: 0.68); also the floating hands' reference."""
    arm_base_height: float = 0.52
    """Arm bases' height above the table top (public code: 0.52); only for embodiment "arm"."""
    hand_start: tuple[float, float, float] = (0.3, 0.3, 0.25)
    """Floating hands' palm centre at q = 0: (|x|, y, height above the table)."""
    # 50 Hz control; dt 0.005 × 4 measured (MuJoCo 4.0.1, 1 CPU thread) against 0.002 × 10 and 0.01 × 2.
    # Resting objects, 1 s, all 31 assets of the default task set: median drift 0.014 mm at 0.005 as at
    # 0.002 (apple, knife, airplane settle 1.6-5 mm; the watch topples: identity is not a rest pose for
    # it); 0.01 doubles the drifts (mouse 11 mm). Fingers pressing random targets onto the objects (2 s,
    # 3 tasks): the same peak object speeds (0.3-0.6 m/s) at every dt, no warnings. 0.005 needs 4 steps
    # per control step instead of 10: ~1.3k vs ~0.6-0.8k control steps/s per thread. 0.01 would also
    # force contact timeconst ≥ 0.02 (2 dt), i.e. softer contacts (leap_hand.CONTACT_SOLREF). What
    # makes 0.005 stable at all: the finger armature (leap_constants) and the arm armature (rm65).
    timestep: float = 0.005
    """Physics step (s)."""
    substeps: int = 4
    """Physics steps per control step: control period = timestep × substeps = 0.02 s (50 Hz)."""
    integrator: str = "implicitfast"
    """MuJoCo integrator: implicit in velocity-dependent forces (actuator kv, damping) and cheap."""
    cone: str = "elliptic"
    """Friction cone; elliptic cones with impratio > 1 reduce slip in grasps."""
    impratio: float = 10.0
    """Friction-to-normal impedance ratio, set on the parent spec (and copied to the hands' so attach does
    not warn). Higher means less slip; Menagerie's LEAP uses 100, MuJoCo's docs suggest ~10 for grasping.
    10 vs 100 made no difference beyond run-to-run noise in physics_colliders.py."""
    iterations: int = 50
    """Max solver iterations (Newton usually converges in a few)."""
    ls_iterations: int = 20
    """Max line-search iterations per solver iteration."""
    object_friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    """Sliding, torsional, rolling friction of the objects; MuJoCo uses the larger value of a pair."""
    object_condim: int = 3
    """Contact dimensionality of the objects (3: sliding friction only; 4 adds torsional)."""
    table_friction: tuple[float, float, float] = (0.8, 0.005, 0.0001)
    """Friction of the table and floor."""

    @property
    def control_dt(self) -> float:
        return self.timestep * self.substeps
