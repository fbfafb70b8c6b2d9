"""How often the physical replay of the reference hands (zero residual) lifts and carries the objects.

Usage: .venv/bin/python benchmarks/replay_lift.py [--taskset T] [--reference '{"grip_squeeze": 0.35}']
       [--env reference.grasp_search.enabled=true] [--group "(lift, vessel, figure)"] [--gravity 1.0]
       [--friction 1.0] [--per-task]
Every valid Train task runs once (no reset noise) in residual mode with zero actions through its stage-1 reference.
Printed per hand: the share of tasks whose object rose more than 3 cm at some step, and the share within 0.1 m of
x̂_0 when the carry ends. --gravity scales the models' gravity and --friction the objects' sliding friction (what a
physics curriculum would change; the env itself never does this).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import torch

from bidexhd.cli.output import parse_group
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides
from bidexhd.sim.reference_config import ReferenceConfig
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.overrides import parse_overrides


def replay_stage1(env: BimanualEnv) -> tuple[torch.Tensor, torch.Tensor]:
    """Step a reset residual-mode env with zero actions through every task's stage-1 reference; per stacked object
    row (left rows, then right): the largest rise above its start height, and its distance to x̂_0 when its env's
    carry ends."""
    n = env.num_envs
    zero = {s: torch.zeros(n, env.action_size) for s in env.agents}
    carry_end = np.concatenate([env.reference.stage1_length.numpy()] * 2) - 1
    start_z = env.quantities()["obj_pos"][:, 2].clone()
    lift, distance = torch.zeros(2 * n), torch.full((2 * n,), np.inf)
    for step in range(int(carry_end.max()) + 1):
        env.step(zero)
        q = env.quantities()
        lift = torch.maximum(lift, q["obj_pos"][:, 2] - start_z)
        to_reference = torch.linalg.vector_norm(q["obj_pos"] - env.task_data.reference_pos, dim=1)
        distance = torch.where(torch.as_tensor(carry_end == step), to_reference, distance)
    return lift, distance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", default="tasks/grab_validated.npz")
    parser.add_argument("--reference", default="{}", help="ReferenceConfig fields as JSON")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="EnvConfig override, dotted for nested fields; repeatable")
    parser.add_argument("--group", default=None, help='one sub-task group, e.g. "(lift, vessel, figure)"')
    parser.add_argument("--gravity", type=float, default=1.0)
    parser.add_argument("--friction", type=float, default=1.0)
    parser.add_argument("--per-task", action="store_true")
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    group = parse_group(args.group) if args.group else None
    tasks = [t for t in taskset.select(split="train") if group is None or t.group == group]
    reference = dataclasses.replace(ReferenceConfig(), **json.loads(args.reference))
    config = EnvConfig(action_mode="residual", object_noise=0.0, reference=reference)
    apply_overrides(config, parse_overrides(args.env))
    env = BimanualEnv(taskset, len(tasks), nthread=2, config=config, tasks=tasks)
    for model in {id(m): m for m in env.physics.models}.values():
        model.opt.gravity[:] = model.opt.gravity * args.gravity
        for side in env.scene.sides.values():
            model.geom_friction[model.geom_bodyid == side.object_body_id, 0] *= args.friction
    env.reset(seed=0)
    n = env.num_envs
    lift, distance = replay_stage1(env)
    env.close()
    lifted, near = lift > 0.03, distance < 0.1
    for name, rows in (("left", slice(0, n)), ("right", slice(n, 2 * n))):
        print(f"{name}: lifted > 3 cm {lifted[rows].float().mean():.3f}, within 0.1 m of x̂_0 at the carry end "
              f"{near[rows].float().mean():.3f}")
    print(f"both within 0.1 m at the carry end: {(near[:n] & near[n:]).float().mean():.3f} of {n} tasks; "
          f"{len(env.reference.missing)} without a reference")
    if args.per_task:
        for i, task in enumerate(tasks):
            print(f"{task.task_id:45s} lift {lift[i]:.3f} {lift[n + i]:.3f}  "
                  f"d(x̂_0) {distance[i]:.3f} {distance[n + i]:.3f}")


if __name__ == "__main__":
    main()
