"""Where the physical replay of the reference hands loses its objects: one group's Train tasks, zero residual.

Usage: .venv/bin/python benchmarks/replay_trace.py "lift,vessel,figure" [--gravity 1] [--friction 1] [--every 20]
Every Train task of the group runs once (no reset noise) in residual mode with zero actions. Printed per task and
every `--every` control steps, for each hand: the object's rise (dz) and sideways travel (dxy) from its start, the
palm–object distance and the distance to x̂_0. --gravity / --friction run the physics assist's scales throughout.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.physics_assist import AssistConfig
from bidexhd.tasks.taskset import DEFAULT_TASKSET, TaskSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("group", help="verb,tool,object")
    parser.add_argument("--taskset", default=DEFAULT_TASKSET.replace("grab_default", "grab_validated"))
    parser.add_argument("--gravity", type=float, default=1.0)
    parser.add_argument("--friction", type=float, default=1.0)
    parser.add_argument("--every", type=int, default=20)
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    tasks = taskset.select(tuple(args.group.split(",")), "train")
    assist = AssistConfig(gravity=args.gravity, friction=args.friction, steps=10**9)
    config = EnvConfig(action_mode="residual", object_noise=0.0, assist=assist)
    env = BimanualEnv(taskset, len(tasks), nthread=1, config=config, tasks=tasks)
    n, zero = env.num_envs, {side: torch.zeros(env.num_envs, env.action_size) for side in env.possible_agents}
    env.reset(seed=0)
    start, rows = env.quantities()["obj_pos"].numpy().copy(), []
    for step in range(env.max_episode_length):
        _, _, terminated, truncated, _ = env.step(zero)
        q = env.quantities()
        pos, palm = q["obj_pos"].numpy(), q["palm_pos"].numpy()
        rows.append((step, pos[:, 2] - start[:, 2], np.linalg.norm(pos[:, :2] - start[:, :2], axis=1),
                     np.linalg.norm(palm - pos, axis=1),
                     np.linalg.norm(pos - env.task_data.reference_pos.numpy(), axis=1)))
        if (terminated["left"] | truncated["left"]).any():  # the first reset would restart that task's objects
            break
    env.close()
    for i, task in enumerate(tasks):
        print(task.task_id)
        for step, dz, dxy, palm, to_ref in rows[:: args.every]:
            hands = [f"{side} dz {dz[r]:+.3f} dxy {dxy[r]:.3f} palm {palm[r]:.3f} to x̂_0 {to_ref[r]:.3f}"
                     for side, r in (("left", i), ("right", i + n))]
            print(f"  step {step:3d}  " + " | ".join(hands))


if __name__ == "__main__":
    main()
