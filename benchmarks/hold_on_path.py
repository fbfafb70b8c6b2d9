"""How long the human grasp holds the objects on their path: every episode starts inside stage 2 at a random frame of
the tracked segment (hands posed from the reference, objects at the demonstration's pose) and ends once an object is
more than `--limit` from its target; prints the median episode length in control steps per group and policy.

Policies: hold (absolute targets kept where the hands start), hold + feedforward (the same, the wrist carried along the
reference's displacement: `track_feedforward`) and replay (zero residual: the reference played on). Gravity 0 and
friction ×3 (the physics assist's start) unless `--true-physics`.

Usage: .venv/bin/python benchmarks/hold_on_path.py TASKSET [--group "(pour, vessel, vessel)" ...] [--envs 32]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from bidexhd.cli.output import parse_group
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides
from bidexhd.tasks.taskset import TaskSet

POLICIES = {"hold": {}, "hold + feedforward": {"track_feedforward": True}, "replay": {"action_mode": "residual"}}


def hold_actions(env: BimanualEnv) -> dict[str, torch.Tensor]:
    """Absolute actions whose joint targets are the current ones (zeros in residual mode: the reference itself)."""
    n = env.num_envs
    if env.config.action_mode == "residual":
        return {side: torch.zeros(n, env.action_size) for side in env.agents}
    scaled = (2 * (env.targets - env._low) / (env._high - env._low) - 1).clamp(-1, 1)
    return {"left": scaled[:, : env.action_size], "right": scaled[:, env.action_size :]}


def median_steps(taskset: TaskSet, group, changes: dict, envs: int, steps: int, limit: float, assist: bool) -> float:
    overrides = {"track_start_share": 1.0, "track_termination": limit, **changes}
    if assist:
        overrides.update({"assist.gravity": 0.0, "assist.friction": 3.0, "assist.steps": 10 * steps})
    env = BimanualEnv(taskset, envs, nthread=1, config=apply_overrides(EnvConfig(), overrides),
                      tasks=taskset.select(group=group, split="train"))
    try:
        env.reset(seed=0)
        lengths, running = [], np.zeros(envs)
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(hold_actions(env))
            running += 1
            done = (terminated["left"] | truncated["left"])[:, 0].numpy()
            lengths += running[done].tolist()
            running[done] = 0
        return float(np.median(lengths)) if lengths else float("nan")
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("taskset")
    parser.add_argument("--group", action="append", default=None)
    parser.add_argument("--envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--limit", type=float, default=0.1)
    parser.add_argument("--true-physics", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    taskset = TaskSet.load(args.taskset)
    groups = [parse_group(g) for g in args.group] if args.group else taskset.groups()
    print("| group | " + " | ".join(POLICIES) + " |")
    print("|---|" + "---|" * len(POLICIES))
    for group in groups:
        cells = [median_steps(taskset, group, changes, args.envs, args.steps, args.limit, not args.true_physics)
                 for changes in POLICIES.values()]
        print(f"| ({', '.join(group)}) | " + " | ".join(f"{c:g}" for c in cells) + " |")


if __name__ == "__main__":
    main()
