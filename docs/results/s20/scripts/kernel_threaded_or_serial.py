import statistics
import sys
import time

import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
for n in map(int, sys.argv[1:]):
    env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
    f = env._fused
    threaded = f.step_physics

    def serial(ctrl, f=f, env=env):
        out = f._outputs()
        blown = env.physics.step(ctrl)
        done = f._kernel(True, f._all_envs, out, blown)
        return (*f._publish(out), done > 0, blown)

    g = torch.Generator().manual_seed(0)
    env.reset(seed=0)
    T = {0: [], 1: []}
    for i in range(600):
        m = (i // 2) % 2
        f.step_physics = threaded if m else serial
        a = {s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents}
        s = time.perf_counter()
        env.step(a)
        d = time.perf_counter() - s
        if i >= 20:
            T[m].append(d)
    env.close()
    med = {k: 1e6 * statistics.median(v) for k, v in T.items()}
    print(n, "serial", round(med[0]), "threaded", round(med[1]), "ratio threaded/serial", round(med[1] / med[0], 3))
