import statistics
import time
import types

import numpy as np
import torch

from bidexhd.sim import fused_post_step as fps
from bidexhd.sim import fused_step as kernel
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
n = 16
env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
K = []
R = []
proxy = types.SimpleNamespace(**{k: getattr(kernel, k) for k in dir(kernel) if not k.startswith("__")})


def ps(*a):
    s = time.perf_counter()
    r = kernel.post_step(*a)
    K.append(time.perf_counter() - s)
    return r


proxy.post_step = ps
fps.kernel = proxy
orig = fps.FusedPostStep.run


def run(self, *a, **k):
    s = time.perf_counter()
    r = orig(self, *a, **k)
    R.append(time.perf_counter() - s)
    return r


fps.FusedPostStep.run = run
g = torch.Generator().manual_seed(0)
env.reset(seed=0)
for _i in range(400):
    a = {s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents}
    env.step(a)
print("kernel cold", round(1e6 * statistics.median(K[40:])), "run", round(1e6 * statistics.median(R[40:])))
blown = np.zeros(n, bool)
env.physics.step = lambda c: blown
K.clear()
R.clear()
for _i in range(400):
    a = {s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents}
    env.step(a)
print("kernel warm", round(1e6 * statistics.median(K[40:])), "run", round(1e6 * statistics.median(R[40:])))
