"""Record what the env step gives, to check a refactor changes nothing (BENCHMARKS.md, issue 14 sections).

`dump` steps the first Train tasks with fixed random actions in four configurations (default; residual with the
pre-shaped approach; the gate / D_quat / align_to_track / track_termination switches with targets observed; w/o
stage 1 with feedforward), on the fused and the torch path, and saves every observation, reward, reward term and
termination flag. `compare` reports, per configuration and path, how many of the arrays both dumps hold differ and by
how much, the arrays only one holds (a reward term the other version lacks), and the largest gap between the fused
and the torch path of each dump.

    PYTHONPATH=<old src> .venv/bin/python benchmarks/step_dump.py dump before.npz
    .venv/bin/python benchmarks/step_dump.py dump after.npz
    .venv/bin/python benchmarks/step_dump.py compare before.npz after.npz
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

CONFIGS = {
    "default": [],
    "residual": ["action_mode=residual", "reference.grasp_approach=preshape"],
    "switches": ["reward.gate=or", "reward.quat_distance=cosine", "reward.align_to_track=true",
                 "track_termination=0.05", "include_targets=true"],
    "nostage1": ["reward.use_stage1=false", "reward.free_steps=20", "track_feedforward=true"],
}
SIDES = ("left", "right")


def dump(taskset_path: str, out: str, num_tasks: int, steps: int) -> None:
    import torch

    from bidexhd.sim.env import BimanualEnv
    from bidexhd.sim.env_config import EnvConfig, apply_overrides
    from bidexhd.tasks.taskset import TaskSet
    from bidexhd.utils.overrides import parse_overrides

    taskset = TaskSet.load(taskset_path)
    tasks = [t for t in taskset.tasks if t.split == "train" and t.valid][:num_tasks]
    arrays = {}
    for name, overrides in CONFIGS.items():
        for fused in (True, False):
            fused_flag = f"fused_cpu_step={str(fused).lower()}"
            config = apply_overrides(EnvConfig(seed=3), parse_overrides([*overrides, fused_flag]))
            env = BimanualEnv(taskset, len(tasks), nthread=1, config=config, tasks=tasks)
            env.reset(seed=1)
            generator = torch.Generator().manual_seed(5)
            for step in range(steps):
                actions = {s: torch.rand(len(tasks), env.action_size, generator=generator) * 2 - 1 for s in SIDES}
                obs, reward, terminated, truncated, info = env.step(actions)
                key = f"{name}/{int(fused)}/{step}"
                for s in SIDES:
                    arrays[f"{key}/obs/{s}"] = obs[s].numpy().copy()
                    arrays[f"{key}/reward/{s}"] = reward[s].numpy().copy()
                    arrays[f"{key}/done/{s}"] = np.stack([terminated[s].numpy(), truncated[s].numpy()])
                    for term, value in info["reward_terms"].items():
                        arrays[f"{key}/{term}/{s}"] = value[s].numpy().copy()
            env.close()
    np.savez_compressed(out, **arrays)
    print(f"wrote {len(arrays)} arrays to {out}")


def compare(first: str, second: str) -> None:
    a, b = np.load(first), np.load(second)
    for label, only in ((first, set(a.files) - set(b.files)), (second, set(b.files) - set(a.files))):
        if only:  # e.g. a reward term one of the versions does not have
            names = sorted({key.split("/")[3] for key in only})
            print(f"only in {label}: {len(only)} arrays ({', '.join(names)})")
    total, unequal, worst = collections.Counter(), collections.Counter(), collections.defaultdict(float)
    for key in sorted(set(a.files) & set(b.files)):
        group = tuple(key.split("/")[:2])
        total[group] += 1
        if not np.array_equal(a[key], b[key]):
            unequal[group] += 1
            worst[group] = max(worst[group], float(np.abs(a[key].astype(float) - b[key].astype(float)).max()))
    for name, fused in sorted(total):
        path = "fused" if fused == "1" else "torch"
        group = (name, fused)
        print(f"{name:9s} {path}: {unequal[group]} of {total[group]} arrays differ (largest difference "
              f"{worst[group]:.2e})")
    for label, data in ((first, a), (second, b)):
        gap = max(float(np.abs(data[k].astype(float) - data[k.replace("/1/", "/0/", 1)].astype(float)).max())
                  for k in data.files if k.split("/")[1] == "1")
        print(f"{label}: largest fused-torch difference {gap:.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    record = commands.add_parser("dump", help="step the env and save what it gives")
    record.add_argument("out", help="the .npz to write")
    record.add_argument("--taskset", default="tasks/grab_validated.npz")
    record.add_argument("--tasks", type=int, default=6, help="Train tasks stepped, one env each")
    record.add_argument("--steps", type=int, default=90, help="control steps per configuration and path")
    check = commands.add_parser("compare", help="compare two dumps")
    check.add_argument("first")
    check.add_argument("second")
    args = parser.parse_args()
    if args.command == "dump":
        dump(args.taskset, args.out, args.tasks, args.steps)
    else:
        compare(args.first, args.second)


if __name__ == "__main__":
    main()
