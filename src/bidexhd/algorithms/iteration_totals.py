"""What every iteration of every run adds up over its steps and writes as its metrics.csv row: finished episodes
(r1/r2), blow-ups, the reward and its terms, env and total throughput, pooled over the ranks."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from bidexhd.algorithms.distributed import DistributedContext
from bidexhd.algorithms.env_adapters import finite
from bidexhd.algorithms.run_log import EpisodeStats


@dataclass
class IterationTotals:
    steps: int = 0
    env_time: float = 0.0
    blowups: int = 0
    reward: float = 0.0
    terms: dict[str, dict[str, float]] = field(default_factory=dict)
    finished: list[dict] = field(default_factory=list)

    def add(self, info: dict, env_time: float) -> None:
        """One control step's `info` from the env (its reward terms per side, blow-ups, finished episodes)."""
        self.steps += 1
        self.env_time += env_time
        if info.get("episode"):
            self.finished.append(info["episode"])
        self.blowups += info["blowups"]
        terms: dict[str, dict[str, torch.Tensor]] = info["reward_terms"]
        self.reward += float(sum(finite(v).mean() for v in terms["r_total"].values()))
        for term, sides in terms.items():
            for side, value in sides.items():
                total = self.terms.setdefault(term, {})
                total[side] = total.get(side, 0.0) + float(finite(value).mean())

    def row(self, rank: DistributedContext, stats: EpisodeStats, *, completed: int, env_steps: int, wall_s: float,
            env_steps_per_iteration: int, elapsed: float) -> dict:
        """The common metrics.csv columns after iteration `completed`. Every rank's finished episodes enter
        `stats` first, so all ranks hold the same r1/r2; `env_steps_per_iteration` (this rank's), blow-ups and
        throughputs add up over the ranks, the mean reward is their mean."""
        for episode in rank.gathered(self.finished):
            stats.add(episode)
        totals = rank.summed({"blowups": self.blowups, "env_fps": env_steps_per_iteration / max(self.env_time, 1e-9),
                              "fps": env_steps_per_iteration / max(elapsed, 1e-9)})
        return {"iteration": completed, "env_steps": env_steps, "wall_s": wall_s, "episodes": stats.episodes,
                **stats.means(), "blowups": int(totals["blowups"]), "env_fps": totals["env_fps"], "fps": totals["fps"],
                "mean_reward": rank.averaged({"r": self.reward / max(self.steps, 1)})["r"]}

    def term_means(self, rank: DistributedContext) -> dict[str, dict[str, float]]:
        """Each reward term's mean per step and side, averaged over the ranks (TensorBoard's reward_terms/)."""
        steps = max(self.steps, 1)
        return rank.averaged({t: {s: v / steps for s, v in sides.items()} for t, sides in self.terms.items()})
