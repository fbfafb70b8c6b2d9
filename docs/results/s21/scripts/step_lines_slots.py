"""Median µs per step of the parts of BimanualEnv.step at N envs (2 physics threads, random actions, after 40
warm-up steps; steps with resets left out), timed by wrapping the methods the step calls, so that the step itself
runs unchanged. Usage: PYTHONPATH=src python step_lines_slots.py N"""
import functools
import statistics
import sys
import time

import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
n = int(sys.argv[1])
env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
parts: dict[str, float] = {}
steps: list[dict[str, float]] = []


def timed(name, method):
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        result = method(*args, **kwargs)
        parts[name] = parts.get(name, 0.0) + time.perf_counter() - start
        return result
    return wrapper


controls = "_joint_controls" if hasattr(env, "_joint_controls") else "_controls"  # the slot version's, or before it
for name, owner, attribute in (("controls", env, controls), ("physics", env.physics, "step"),
                               ("post_step", env, "_post_step"), ("resets", env, "_reset_envs"),
                               ("observations", env, "_observations")):
    setattr(owner, attribute, timed(name, getattr(owner, attribute)))
generator = torch.Generator().manual_seed(0)
env.reset(seed=0)
for _ in range(240):
    actions = {s: torch.rand(n, env.action_size, generator=generator) * 2 - 1 for s in env.agents}
    parts.clear()
    start = time.perf_counter()
    env.step(actions)
    parts["whole step"] = time.perf_counter() - start
    steps.append(dict(parts))
kept = [s for s in steps[40:] if "resets" not in s]
names = ["controls", "physics", "post_step", "observations", "whole step"]
print(n, len(kept), {k: round(1e6 * statistics.median(s[k] for s in kept), 1) for k in names})
