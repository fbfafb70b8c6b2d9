"""The reference hands' settings (`sim/reference_hands.py`): approach, grasp, carry, smoothing and checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from bidexhd.sim.grasp_search import GraspSearchConfig
from bidexhd.sim.retarget import RetargetConfig


@dataclass(kw_only=True)
class ReferenceConfig:
    approach_speed: float = 0.4
    """m/s: palm speed of the approach (minimum-jerk profile; the peak is 1.9× this)."""
    approach_turn_speed: float = 3.0
    """rad/s: palm turning speed of the approach."""
    approach_clearance: float = 0.06
    """m: the approach passes this far above the pre-grasp before descending onto it."""
    descend_seconds: float = 0.4
    """Duration of the descent from the clearance point onto the pre-grasp."""
    grip_squeeze: float = 0.15
    """rad: flexion joints close this far past the retargeted fingers from the grasp on."""
    grip_steps: int = 10
    """Control steps over which the squeeze ramps in, at the end of the grasp."""
    carry_speed: float = 0.2
    """m/s: object speed of the carry from its start pose to x̂_0."""
    carry_turn_speed: float = 1.0
    """rad/s: object turning speed of the carry."""
    smoothing_sigma: float = 1.0
    """Control steps: σ of the zero-phase Gaussian applied before the limiter (removes frame jitter)."""
    max_velocity: tuple[float, float, float] = (0.05, 0.4, 0.25)
    """Largest change per control step of a wrist slide (m), a wrist hinge or arm joint (rad), a finger (rad)."""
    max_acceleration: tuple[float, float, float] = (0.02, 0.1, 0.08)
    """Largest change of that change per control step, in the same order."""
    palm_position_tolerance: float = 0.03
    """m: a tracked frame misses when the reference palm is this far from the palm target (replay validation)."""
    palm_rotation_tolerance: float = 0.5
    """rad: or turned this far from it."""
    palm_miss_share: float = 0.25
    """Largest share of tracked frames that may miss; above it the reference is flagged unusable. Looser than
    replay validation's 5 %: near the floating wrist's Euler singularity (inspect tasks turn the tool by up to
    180°) the bounded hinge rates leave the palm turned off its target for a few frames (BENCHMARKS.md)."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """The retargeting the reference is built from."""
    grasp_search: GraspSearchConfig = field(default_factory=GraspSearchConfig)
    """Off by default: each side's placed grasp as the human's. On: the palm offset and closure that best hold the
    object when stage 1 is replayed physically (sim/grasp_search.py)."""
    wrist_chart: bool = False
    """Floating wrist: turn each side's hinge axes so that the episode's palm rotations stay away from gimbal lock
    (sim/wrist_chart.py); the env's physics then uses the same axes. False: the world-aligned axes everywhere."""
    chart_keep_margin: float = 0.6
    """rad: the world-aligned chart is kept where every palm rotation of the episode stays this far from its lock."""
    servo_lead: float = 0.0
    """Fraction of each joint's servo lag by which the commanded reference leads its pose (sim/servo_lead.py): the
    env's residual targets and the grasp search's replays play the commanded rows. 0: the poses themselves."""
    grasp_approach: Literal["human", "preshape"] = "human"
    """How the hand reaches its grasp. "human": the human's own motion relative to the object (frames 0 … g).
    "preshape": the grasp's palm pose backed off `preshape_standoff` from the object's centre with the flexion
    joints opened by `preshape_opening`, then straight in, then every finger closes at once (the human's motion
    sweeps the larger LEAP hand into the objects and knocks them over before any grasp: BENCHMARKS.md, session 14)."""
    preshape_standoff: float = 0.05
    """m: the pre-grasp palm stands this far back from the grasp, on the line from the object's centre."""
    preshape_opening: float = 0.5
    """rad: the pre-grasp's flexion joints are the grasp's opened by this (within their range)."""
    insert_seconds: float = 0.5
    """Duration of the straight move from the pre-grasp onto the grasp (fingers still open)."""
    close_seconds: float = 0.4
    """Duration of the fingers' closing from the pre-shape onto the grasp's fingers (minimum jerk)."""
    clear_table: bool = False
    """Turn each placed grasp about its object's centre until the hand clears the table (sim/table_clearance.py):
    most placed grasps put a hand geom into the table top. The grasp search, when on, starts from the turned grasp."""
    table_margin: float = 0.005
    """m: the clearance every hand geom keeps above the table at the grasp (closed, and pre-shaped if so)."""
    max_tilt: float = 1.5708
    """rad: the largest turn tried (6 tilt angles up to it, about 12 horizontal axes each)."""
