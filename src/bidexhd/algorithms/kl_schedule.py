"""The KL-adaptive step size of the teachers, which may leave the critic's step size alone.

skrl's `KLAdaptiveLR` scales every parameter group of the optimizer by the policy's KL. The teachers' optimizer
holds the policy and the critic together, so a policy whose KL runs high throttles its critic too: on the 2-core
runs (64 envs, 512 samples per update) the step size sat at 1e-5–1e-4 for the whole run while the value loss stayed
at 1–30 (BENCHMARKS.md, "Residual teachers that drift from the replay", session 11). With
`TeacherConfig.critic_learning_rate` the critic's parameters form their own group, marked `fixed_lr`, which this
schedule leaves at its step size.
"""

from __future__ import annotations

import torch
from skrl.resources.schedulers.torch import KLAdaptiveLR


class PolicyKLAdaptiveLR(KLAdaptiveLR):
    """skrl's KL-adaptive schedule on every group but those marked `fixed_lr`; without such a group it is skrl's."""

    def step(self, kl: torch.Tensor | float | None = None, *, epoch: int | None = None) -> None:
        fixed = [(group, group["lr"]) for group in self.optimizer.param_groups if group.get("fixed_lr")]
        super().step(kl, epoch=epoch)
        for group, lr in fixed:
            group["lr"] = lr
        self._last_lr = [group["lr"] for group in self.optimizer.param_groups]


def parameter_groups(parameters: list[torch.nn.Parameter], policy: torch.nn.Module,
                     critic_learning_rate: float | None) -> list[dict]:
    """The optimizer's groups: all `parameters` in one (skrl's), or, with a critic step size, the policy's in one
    group and the rest (the critic's) in a `fixed_lr` group at that step size."""
    if critic_learning_rate is None:
        return [{"params": parameters}]
    owned = {id(p) for p in policy.parameters()}
    return [{"params": [p for p in parameters if id(p) in owned]},
            {"params": [p for p in parameters if id(p) not in owned], "lr": critic_learning_rate, "fixed_lr": True}]
