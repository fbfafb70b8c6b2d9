"""Help first, then remove it: training starts with weaker gravity and more friction, both going linearly to the
true physics (ManipTrans' curriculum, notes/demo-guided-control.md), so that a replayed human grasp lifts the
objects early in training and the policy learns to hold them as the help fades; optionally a virtual object
controller carries the objects along their path in stage 2 and fades too (DexMachina's; sim/object_guide.py).
Evaluation, baselines and students always run the true physics (`env_config.without_training_aids`)."""

from __future__ import annotations

from dataclasses import dataclass

from bidexhd.errors import ArgumentError
from bidexhd.utils.config_checks import check_count, check_number


@dataclass(kw_only=True)
class AssistConfig:
    gravity: float = 1.0
    """Gravity scale at the first control step (0: objects float; 1: no help)."""
    friction: float = 1.0
    """Scale of every geom's friction coefficients at the first control step (ManipTrans starts at 3)."""
    steps: int = 0
    """Control steps of each env over which both scales go linearly to 1; 0 switches the assist off."""
    object_stiffness: float = 0.0
    """Virtual object controller (sim/object_guide.py): k_p, acceleration per metre (and per radian) of pose error
    (1/s²), at the first control step; 0 switches it off. 200 with `object_damping` 20 is a damped pull of ~0.3 s
    that the 50 Hz zero-order hold keeps stable."""
    object_damping: float = 20.0
    """The controller's k_d (1/s) on the velocity error to the demonstration's velocity."""
    object_steps: int = 0
    """Control steps of each env over which the controller fades linearly to zero (0: `steps`)."""

    def __post_init__(self) -> None:
        check_number(self, "gravity", minimum=0, maximum=1)
        check_number(self, "friction", minimum=1)
        check_count(self, "steps", minimum=0)
        check_number(self, "object_stiffness", minimum=0)
        check_number(self, "object_damping", minimum=0)
        check_count(self, "object_steps", minimum=0)
        if self.object_stiffness > 0 and self.object_steps == 0 and self.steps == 0:
            raise ArgumentError("AssistConfig", "object_steps", "the object controller needs object_steps (or steps) "
                                "> 0 to fade over; it never runs in evaluation")

    @property
    def active(self) -> bool:
        return self.steps > 0 and (self.gravity != 1.0 or self.friction != 1.0)

    @property
    def guides_objects(self) -> bool:
        return self.object_stiffness > 0

    def object_scale(self, step: int) -> float:
        """The object controller's strength at an env's control step `step`: 1 at the start, 0 after its steps."""
        if not self.guides_objects:
            return 0.0
        return max(0.0, 1.0 - max(0, step) / (self.object_steps or self.steps))

    def scales(self, step: int) -> tuple[float, float]:
        """(gravity scale, friction scale) at an env's control step `step` (counted from the start of training)."""
        if not self.active:
            return 1.0, 1.0
        done = min(1.0, max(0, step) / self.steps)
        return self.gravity + (1.0 - self.gravity) * done, self.friction + (1.0 - self.friction) * done
