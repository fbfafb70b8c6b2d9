"""Per-episode BiDexHD metrics r1 and r2 (paper §5.1), for several thresholds ε at once.

Each ε serves as both ε_succ and ε_track (the paper's sensitivity study, Table 4, varies them together), so
every threshold runs its own stage machine for the metrics; the env's own stage machine (reward, observations,
terminations, the residual reference clock) switches at the training ε_succ and is not touched by them.

- r1 = 1 if at some point of the episode both the object and the tool have been within ε of their
  reference positions x̂_0 for u consecutive control steps (stage-1 success), else 0.
- Threshold ε's stage 2 starts at the step that hold completes (the step r1@ε becomes 1), `reach_ε`, and
  tracks index i_ε = ⌈(step − reach_ε) / f⌉ clipped to [0, l − 1], as StageTracker does for ε_succ.
- r2 = (1 / l) Σ_{i=0}^{l−1} 1(both within ε of x̂_i at step t_i), l = the task's demo length. t_i is the
  *last* control step of the episode whose index i_ε is i: with i = ⌈Δt / f⌉ that is Δt = i·f, the step the
  paper's i = t_i / f names, and the policy has had all f steps to get there. So each demo index counts
  once; an index never reached (threshold ε's stage 2 not reached, or the episode ended first) is a miss.

For the threshold equal to the training ε_succ (with the stage-1 hold switched on, `RewardConfig.use_stage1`)
the clock is the env's own, step for step, so its r1/r2 are what they were when r2 followed the env's stage
machine. Consequences for the others:
- a stricter ε (its hold completes later, or never) runs a later clock; the episode terminates when the env's
  own tracked segment is finished, so that threshold's last indices are never reached and count as misses.
  That is intended: it measures tracking on the ε clock, and the env gives no extra time for it.
- a looser ε starts earlier, reaches l − 1 first and holds it until the episode ends; index l − 1 is judged
  at the episode's last step.
- in the w/o stage-1 ablation (`use_stage1=False`) the env switches after a fixed number of steps; the
  metrics still follow the holds, so r2@ε is 0 wherever r1@ε is 0 (the paper's reading of that ablation).

Averaging over episodes (and over sub-tasks) is left to the caller: `finish` returns per-env values.

A threshold's clock and its index bookkeeping are the elementwise functions `threshold_clock` and `commit_index`:
EpisodeMetrics runs them on (K, N) tensors and the fused CPU kernel compiles the same code for one env and
threshold (sim/elementwise.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

# the elementwise functions use only these primitives, which fused_step rebinds to scalar ones
from bidexhd.sim.elementwise import maximum, minimum, where
from bidexhd.sim.vector_math import distances

DEFAULT_THRESHOLDS = (0.05, 0.075, 0.1)


def threshold_clock(run, r1, elapsed, within, u, frequency, length):
    """One control step of a threshold's own stage machine: (run, r1, elapsed, index) after it. `within`: both
    objects are within ε of x̂_0 now; the hold, once met (r1), starts that threshold's stage 2 for the rest of the
    episode, and `index` is its tracking index ⌈elapsed / f⌉ clipped to [0, l − 1]."""
    run = where(within, run + 1, 0)
    r1 = where(r1, r1, run >= u)
    elapsed = where(r1, elapsed + 1, elapsed)
    return run, r1, elapsed, maximum(minimum((elapsed + frequency - 1) // frequency, length - 1), 0)


def commit_index(r1, pending, stored, hits, index, within_track):
    """(hits, pending, stored) after a step at tracking `index`, with both objects within ε of x̂_index or not
    (`within_track`): once the index moves on, the previous index's last step has passed and is committed."""
    moved_on = where(r1, where(stored >= 0, index != stored, False), False)
    hits = where(pending, where(moved_on, hits + 1, hits), hits)
    return hits, where(r1, within_track, pending), where(r1, index, stored)


class EpisodeMetrics:
    """Running r1/r2 state of `num_envs` envs for every threshold; `finish` reports and resets envs.

    State (K thresholds, N envs; assigned in place on resets, as the fused CPU step views it): `run` (K, N)
    consecutive steps within ε of x̂_0; `r1` (K, N) the hold was met, i.e. threshold k is in its stage 2;
    `elapsed` (K, N) steps since the hold was met (0 on its step, −1 before); `index` (K, N) the tracking index
    of the latest stage-2 step (−1: none yet); `pending` (K, N) whether both were within ε at it; `hits` (K, N)
    committed indices; `length` (N,) l.
    """

    def __init__(self, num_envs: int, thresholds: Sequence[float] = DEFAULT_THRESHOLDS, u: int = 10,
                 device: torch.device | str = "cpu"):
        self.device = torch.device(device)
        self.thresholds = tuple(float(t) for t in thresholds)
        self.u = u
        self._eps = torch.tensor(self.thresholds, device=self.device).unsqueeze(1)  # (K, 1)
        k = len(self.thresholds)
        self.run = torch.zeros(k, num_envs, dtype=torch.long, device=self.device)
        self.r1 = torch.zeros(k, num_envs, dtype=torch.bool, device=self.device)
        self.elapsed = torch.full((k, num_envs), -1, dtype=torch.long, device=self.device)
        self.hits = torch.zeros(k, num_envs, dtype=torch.long, device=self.device)
        # whether both were within ε at the latest step carrying `index`; committed once the index moves on
        self.pending = torch.zeros(k, num_envs, dtype=torch.bool, device=self.device)
        self.index = torch.full((k, num_envs), -1, dtype=torch.long, device=self.device)
        self.length = torch.ones(num_envs, dtype=torch.long, device=self.device)
        self._rows = torch.arange(2 * num_envs, device=self.device)

    def numpy_views(self) -> dict[str, np.ndarray]:
        """The thresholds `eps` (K,) and the state as numpy views sharing the tensors' storage (CPU only), for code
        that advances it in place (the fused CPU step); `update` rebinds its tensors, so that code must not mix with
        it, and `finish` and `reset` assign in place."""
        views = {name: getattr(self, name).numpy() for name in ("run", "r1", "elapsed", "hits", "pending", "index",
                                                                 "length")}
        return {"eps": self._eps.numpy().ravel(), **views}

    def keys(self) -> list[str]:
        return [f"{name}@{eps:g}" for eps in self.thresholds for name in ("r1", "r2")]

    def update(self, stage1_dist_left: Tensor, stage1_dist_right: Tensor, object_pos: Tensor, track_pos: Tensor,
               track_length: int | Tensor, frequency: int | Tensor) -> None:
        """One control step. stage1_dist_*: ‖x − x̂_0‖ (N,); object_pos: the objects' positions stacked by side
        (2N, 3), rows 0..N−1 left; track_pos: the tracked segments x̂_i (2N, L, 3), padded past l; track_length:
        l, and frequency: f, each an int or (N,)."""
        eps, n = self._eps, self.length.shape[0]
        both_ref = (stage1_dist_left <= eps) & (stage1_dist_right <= eps)
        length = torch.as_tensor(track_length, device=self.device).expand(n)
        f = torch.as_tensor(frequency, device=self.device).expand(n)
        self.run, self.r1, self.elapsed, index = threshold_clock(self.run, self.r1, self.elapsed, both_ref, self.u,
                                                                 f, length)  # index (K, N)
        target = track_pos[self._rows, torch.cat((index, index), dim=1)]  # (K, 2N, 3)
        distance = distances(object_pos, target)
        both_track = (distance[:, :n] <= eps) & (distance[:, n:] <= eps)
        self.hits, self.pending, self.index = commit_index(self.r1, self.pending, self.index, self.hits, index,
                                                           both_track)
        self.length = length.clone()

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
        self.reset(env_ids)
        return out

    def reset(self, env_ids: Tensor) -> None:
        """Start new episodes for the given envs (index tensor or bool mask), in place."""
        self.run[:, env_ids] = 0
        self.r1[:, env_ids] = False
        self.elapsed[:, env_ids] = -1
        self.hits[:, env_ids] = 0
        self.pending[:, env_ids] = False
        self.index[:, env_ids] = -1
