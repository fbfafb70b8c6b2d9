import statistics
import time

import numpy as np
import torch

from bidexhd.sim import fused_post_step as fps
from bidexhd.sim import fused_step as kernel
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.observation_layout import QUANTITY_SIZE
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
n = 16
env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
f = env._fused
rows, size, _ = f._shapes
bufs = [
    kernel.Outputs(
        np.empty((rows, QUANTITY_SIZE), np.float32),
        np.empty((rows, size), np.float32),
        np.zeros((2, len(kernel.TERM_KEYS), n), np.float32),
        np.zeros((n, 1), np.bool_),
        np.zeros((n, 1), np.bool_),
    )
    for _ in range(2)
]
K = len(kernel.TERM_KEYS)
orig = fps.FusedPostStep.run
cnt = [0]


def pre(self, advance, blown=None):
    cnt[0] += 1
    out = bufs[cnt[0] % 2]
    out.terms[:] = 0
    out.terminated[:] = False
    out.truncated[:] = False
    done = kernel.post_step(
        advance,
        self.env.physics.state,
        self.env.physics.sensordata,
        self.params,
        self.layout,
        self.task,
        self.stages,
        self.metrics,
        self.env.prev_action.numpy(),
        out,
        self._no_blow_up if blown is None else blown,
        self._episode_step,
        self._episode_limit,
        self.reference,
    )
    self.observations, self._quantities = torch.from_numpy(out.observations), out.quantities
    views = torch.from_numpy(out.terms).view(2 * K, n).unbind(0)
    by_side = {name: {"left": views[k], "right": views[K + k]} for k, name in enumerate(kernel.TERM_KEYS)}
    return by_side, torch.from_numpy(out.terminated), torch.from_numpy(out.truncated), done > 0


ps, spent = env.physics.step, []


def timed(c):
    s = time.perf_counter()
    b = ps(c)
    spent.append(time.perf_counter() - s)
    return b


env.physics.step = timed
g = torch.Generator().manual_seed(0)
env.reset(seed=0)
own = {0: [], 1: []}
for i in range(1200):
    mode = i % 2
    fps.FusedPostStep.run = pre if mode else orig
    a = {s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents}
    s = time.perf_counter()
    env.step(a)
    d = time.perf_counter() - s
    if i >= 20:
        own[mode].append(d - spent[-1])
print({k: round(1e6 * statistics.median(v)) for k, v in own.items()})
