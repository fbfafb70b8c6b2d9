"""Typed configuration of task construction (paper §4.2 and appendix B.1)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields


@dataclass(kw_only=True)
class TaskBuildConfig:
    table_height: float = 0.7
    """Height of the table top in the simulator (m); demonstration z = 0 maps onto it."""
    workspace_centre: tuple[float, float] = (0.0, 0.5)
    """Sim xy (m) the tool–object midpoint of the demonstration's first frame is moved to: 0.5 m in
    front of the robot bases (paper B.4)."""
    table_clearance: float = 0.001
    """Gap (m) left between the lower object's lowest point and the table at the first frame."""

    reference_distance_change: float = 0.01
    """A change of the tool–object distance larger than this (m) from its initial value marks the
    reference timestep (the paper's "first sudden change")."""
    reference_contact_distance: float | None = 0.02
    """Ours, not the paper's: the distance change marks the reference only in frames where both hands have a
    fingertip within this (m) of their object's surface (sampled); GRAB's scissors slide before any hand reaches
    them. None: the paper's rule alone."""
    smoothing_seconds: float = 0.1
    """Width of the centred moving average applied before detecting key frames."""
    fallback_rise: float = 0.01
    """Fallback rule: first frame where either object rises more than this (m)."""
    fallback_fraction: float = 0.2
    """Last-resort reference timestep as a fraction of the demonstration length."""
    end_speed: float = 0.02
    """The end timestep is the last frame where either object moves faster than this (m/s)."""
    min_track_frames: int = 10
    """Tasks whose tracked segment (reference..end) is shorter are rejected."""

    palm_offset: tuple[float, float, float] = (0.045, 0.0, 0.0)
    """Robot palm target in the human hand frame (x toward the fingers): where the palm centre sits
    relative to the human wrist joint."""

    grasp_samples: int = 1024
    """Surface points sampled per object to find the functional grasp centre (paper: 1024)."""
    grasp_neighbours: int = 50
    """Grasp centre = mean of the L nearest samples to the wrist+fingertip centroid (paper: L = 50)."""
    student_points: int = 4096
    """Surface points stored per object for the student's point cloud (paper: 4096)."""
    seed: int = 0
    """Seed of every sampling step; equal seeds give identical task sets."""

    coacd_threshold: float = 0.05
    """CoACD concavity threshold for meshes that ship without convex pieces."""
    coacd_max_pieces: int = 32
    """Upper bound on convex pieces per object."""

    train_fraction: float = 0.8
    """Share of each group's tasks (in sequence order) used for training."""
    min_group_size_for_test: int = 5
    """Groups with fewer tasks go entirely to training (as in the public BiDexHD code)."""
    groups: list[tuple[str, str, str]] = field(default_factory=list)
    """Restrict construction to these sub-task groups (empty = all)."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> TaskBuildConfig:
        """The config `to_dict` gave, also after a JSON round trip (lists back to tuples); keys it does not
        know are ignored and missing ones keep their defaults, so older task sets load too."""
        known = {f.name for f in fields(cls)}
        kwargs = {}
        for key, value in values.items():
            if key == "groups":
                kwargs[key] = [tuple(g) for g in value]
            elif key in known:
                kwargs[key] = tuple(value) if isinstance(value, list) else value
        return cls(**kwargs)
