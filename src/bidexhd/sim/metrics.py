"""Per-episode BiDexHD metrics r1 and r2 (paper §5.1), for several thresholds ε at once.

Each ε serves as both ε_succ and ε_track (the paper's sensitivity study varies them together).

- r1 = 1 if at some point of the episode both the object and the tool have been within ε of their
  reference positions x̂_0 for u consecutive control steps (stage-1 success), else 0. It is measured on
  the distances alone, over the whole episode, independently of the training stage switch.
- r2 = (1 / l) Σ_{i=0}^{l−1} 1(both within ε of x̂_i at step t_i), l = the task's demo length. t_i is the
  *last* control step of the episode whose tracking index is i: with StageTracker's i = ⌈Δt / f⌉ that is
  Δt = i·f, the step the paper's i = t_i / f names, and the policy has had all f steps to get there. So
  each demo index counts once; an index never reached (stage 2 not reached, or the episode ended first)
  counts as a miss. Indices are assumed non-decreasing within an episode, as StageTracker produces them.

Averaging over episodes (and over sub-tasks) is left to the caller: `finish` returns per-env values.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

DEFAULT_THRESHOLDS = (0.05, 0.075, 0.1)


class EpisodeMetrics:
    """Running r1/r2 state of `num_envs` envs for every threshold; `finish` reports and resets envs."""

    def __init__(self, num_envs: int, thresholds: Sequence[float] = DEFAULT_THRESHOLDS, u: int = 10,
                 device: torch.device | str = "cpu"):
        self.device = torch.device(device)
        self.thresholds = tuple(float(t) for t in thresholds)
        self.u = u
        self._eps = torch.tensor(self.thresholds, device=self.device).unsqueeze(1)  # (K, 1)
        k = len(self.thresholds)
        self.run = torch.zeros(k, num_envs, dtype=torch.long, device=self.device)
        self.r1 = torch.zeros(k, num_envs, dtype=torch.bool, device=self.device)
        self.hits = torch.zeros(k, num_envs, dtype=torch.long, device=self.device)
        # whether both were within ε at the latest step carrying `index`; committed once the index moves on
        self.pending = torch.zeros(k, num_envs, dtype=torch.bool, device=self.device)
        self.index = torch.full((num_envs,), -1, dtype=torch.long, device=self.device)  # −1: no index yet
        self.length = torch.ones(num_envs, dtype=torch.long, device=self.device)

    def keys(self) -> list[str]:
        return [f"{name}@{eps:g}" for eps in self.thresholds for name in ("r1", "r2")]

    def update(self, stage1_dist_left: Tensor, stage1_dist_right: Tensor, stage2: Tensor, tracking_index: Tensor,
               track_dist_left: Tensor, track_dist_right: Tensor, track_length: int | Tensor) -> None:
        """One control step. stage1_dist_*: ‖x − x̂_0‖ (N,); track_dist_*: ‖x − x̂_i‖ (N,) at the current
        `tracking_index` (N,) long, which only counts where `stage2` (N,) bool; track_length: l, int or (N,)."""
        eps = self._eps
        both_ref = (stage1_dist_left <= eps) & (stage1_dist_right <= eps)
        self.run = (self.run + 1) * both_ref
        self.r1 |= self.run >= self.u

        stage2 = stage2.to(torch.bool)
        moved_on = stage2 & (self.index >= 0) & (tracking_index != self.index)
        self.hits += self.pending & moved_on  # the previous index's last step has passed: commit it
        both_track = (track_dist_left <= eps) & (track_dist_right <= eps)
        self.pending = torch.where(stage2, both_track, self.pending)
        self.index = torch.where(stage2, tracking_index.to(torch.long), self.index)
        self.length = torch.as_tensor(track_length, device=self.device).expand_as(self.length).clone()

    def finish(self, env_ids: Tensor) -> dict[str, Tensor]:
        """r1 and r2 (float, shape (len(env_ids),)) per threshold, keys "r1@0.1", "r2@0.1", …, for the envs whose
        episodes end now (index tensor or bool mask); their state is then reset for the next episode."""
        hits = self.hits[:, env_ids] + self.pending[:, env_ids]  # the current index's last step is now
        r2 = hits.float() / self.length[env_ids].clamp_min(1)
        r1 = self.r1[:, env_ids].float()
        out = {}
        for k, eps in enumerate(self.thresholds):
            out[f"r1@{eps:g}"] = r1[k]
            out[f"r2@{eps:g}"] = r2[k].clamp_max(1.0)
        self.run[:, env_ids] = 0
        self.r1[:, env_ids] = False
        self.hits[:, env_ids] = 0
        self.pending[:, env_ids] = False
        self.index[env_ids] = -1
        return out
