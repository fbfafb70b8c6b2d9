"""Help first, then remove it: training starts with weaker gravity and more friction, both going linearly to the
true physics (ManipTrans' curriculum, notes/demo-guided-control.md), so that a replayed human grasp lifts the
objects early in training and the policy learns to hold them as the help fades. Evaluation, baselines and students
always run the true physics (`env_config.without_training_aids`)."""

from __future__ import annotations

from dataclasses import dataclass

from bidexhd.utils.config_checks import check_count, check_number


@dataclass(kw_only=True)
class AssistConfig:
    gravity: float = 1.0
    """Gravity scale at the first control step (0: objects float; 1: no help)."""
    friction: float = 1.0
    """Scale of every geom's friction coefficients at the first control step (ManipTrans starts at 3)."""
    steps: int = 0
    """Control steps of each env over which both scales go linearly to 1; 0 switches the assist off."""

    def __post_init__(self) -> None:
        check_number(self, "gravity", minimum=0, maximum=1)
        check_number(self, "friction", minimum=1)
        check_count(self, "steps", minimum=0)

    @property
    def active(self) -> bool:
        return self.steps > 0 and (self.gravity != 1.0 or self.friction != 1.0)

    def scales(self, step: int) -> tuple[float, float]:
        """(gravity scale, friction scale) at an env's control step `step` (counted from the start of training)."""
        if not self.active:
            return 1.0, 1.0
        done = min(1.0, max(0, step) / self.steps)
        return self.gravity + (1.0 - self.gravity) * done, self.friction + (1.0 - self.friction) * done
