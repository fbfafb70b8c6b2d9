import cProfile
import pstats
import time

import numpy as np
import torch

from bidexhd.sim import fused_step as kernel
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.observation_layout import QUANTITY_SIZE
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
n = 16
env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
g = torch.Generator().manual_seed(0)
env.reset(seed=0)
a = {s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents}
for _ in range(20):
    env.step(a)
f = env._fused


def t(fn, k=2000):
    fn()
    s = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - s) / k * 1e6


rows, size, _ = f._shapes


def mk():
    return kernel.Outputs(
        np.empty((rows, QUANTITY_SIZE), np.float32),
        np.empty((rows, size), np.float32),
        np.zeros((2, len(kernel.TERM_KEYS), n), np.float32),
        np.zeros((n, 1), np.bool_),
        np.zeros((n, 1), np.bool_),
    )


out = mk()
args = (
    False,
    env.physics.state,
    env.physics.sensordata,
    f.params,
    f.layout,
    f.task,
    f.stages,
    f.metrics,
    env.prev_action.numpy(),
    out,
    f._no_blow_up,
    f._episode_step.copy(),
    f._episode_limit,
    f.reference,
)
print("outputs", t(mk))
print("kernel(advance False)", t(lambda: kernel.post_step(*args)))
print("run(False)", t(lambda: f.run(False)))
print("controls", t(lambda: env._controls(a)))
print("prev_action.numpy", t(lambda: env.prev_action.numpy()))
print("observations", t(lambda: env._observations()))
print("physics.step", t(lambda: env.physics.step(np.zeros((n, env.scene.model.nu))), 300))
print("step", t(lambda: env.step(a), 300))
blown = np.zeros(n, bool)
real = env.physics.step
env.physics.step = lambda c: blown
print("step without physics", t(lambda: env.step(a), 2000))
pr = cProfile.Profile()
pr.enable()
for _ in range(2000):
    env.step(a)
pr.disable()
pstats.Stats(pr).sort_stats("tottime").print_stats(20)
