"""Do other contact or solver settings make the physical replay of the reference hold the objects?

For each variant (EnvConfig fields, dotted, as JSON), in the true physics, over every valid Train task:
- the replay through stage 1 (residual mode, zero actions, one env per task, no reset noise): the share of object
  sides lifted more than 3 cm, the share of tasks with both objects within 0.1 m of x̂_0 when the carry ends, and the
  CPU seconds its steps took;
- starts on the tracked path (`track_start_share` 1, replay, ended once an object is 0.1 m off its target, 72 envs,
  150 control steps): the median and mean episode length in control steps.

Usage: .venv/bin/python benchmarks/contact_settings.py [--taskset T] \
           '{"default": {}, "condim 4": {"scene.object_condim": 4}, "pyramidal": {"scene.cone": "pyramidal"}}'
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from replay_lift import replay_stage1  # the script's folder is on sys.path

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides
from bidexhd.tasks.taskset import TaskSet


def config_with(variant: dict, **more) -> EnvConfig:
    values = {key: tuple(v) if isinstance(v, list) else v for key, v in variant.items()}
    return apply_overrides(EnvConfig(), {**values, **more})


def replay_through_stage1(taskset: TaskSet, variant: dict) -> tuple[float, float, float]:
    tasks = taskset.select(split="train")
    env = BimanualEnv(taskset, len(tasks), nthread=1, tasks=tasks,
                      config=config_with(variant, action_mode="residual", object_noise=0.0))
    try:
        env.reset(seed=0)
        cpu = time.process_time()
        lift, distance = replay_stage1(env)
        cpu = time.process_time() - cpu
    finally:
        env.close()
    n = env.num_envs
    near = distance < 0.1
    return float((lift > 0.03).float().mean()), float((near[:n] & near[n:]).float().mean()), cpu


def steps_on_path(taskset: TaskSet, variant: dict, envs: int = 72, steps: int = 150) -> tuple[float, float]:
    config = config_with(variant, track_start_share=1.0, track_termination=0.1, action_mode="residual")
    env = BimanualEnv(taskset, envs, nthread=1, config=config, tasks=taskset.select(split="train"))
    try:
        env.reset(seed=0)
        zero = {s: torch.zeros(envs, env.action_size) for s in env.agents}
        lengths, running = [], np.zeros(envs)
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(zero)
            running += 1
            done = (terminated["left"] | truncated["left"])[:, 0].numpy()
            lengths += running[done].tolist()
            running[done] = 0
    finally:
        env.close()
    return float(np.median(lengths)), float(np.mean(lengths))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="?", default='{"default": {}}', help="{name: {EnvConfig field: value}}")
    parser.add_argument("--taskset", default="tasks/grab_validated.npz")
    args = parser.parse_args()
    torch.set_num_threads(1)
    taskset = TaskSet.load(args.taskset)
    print("| variant | replay: sides lifted > 3 cm | both near x̂_0 at carry end | replay CPU-s | on the path: median "
          "/ mean steps |\n|---|---|---|---|---|")
    for name, variant in json.loads(args.variants).items():
        lifted, near, cpu = replay_through_stage1(taskset, variant)
        median, mean = steps_on_path(taskset, variant)
        print(f"| {name} | {lifted:.3f} | {near:.3f} | {cpu:.1f} | {median:g} / {mean:.1f} |", flush=True)


if __name__ == "__main__":
    main()
