import statistics
import sys
import time

import torch

from bidexhd.sim.env import SIDES, BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet

torch.set_num_threads(1)
ts = TaskSet.load("tasks/grab_validated.npz")
n = int(sys.argv[1])
env = BimanualEnv(ts, n, nthread=2, config=EnvConfig(), tasks=ts.select())
g = torch.Generator().manual_seed(0)
env.reset(seed=0)
acts = [{s: torch.rand(n, env.action_size, generator=g) * 2 - 1 for s in env.agents} for _ in range(240)]
T = []
pc = time.perf_counter


def step(self, actions):
    t0 = pc()
    _, self.targets, ctrl, self.prev_action = self._controls(actions)
    self.residual = self._next_residual
    self._apply_assist()
    t1 = pc()
    blown = self.physics.step(ctrl)
    t2 = pc()
    terms, terminated, truncated, any_done = self._post_step(blown)
    t3 = pc()
    info = {"reward_terms": terms, "blowups": int(blown.sum())}
    self.blowups += info["blowups"]
    if any_done:
        ids = torch.nonzero((terminated | truncated)[:, 0]).flatten()
        info["episode"] = {k: v.cpu() for k, v in self.metrics.finish(ids).items()}
        self._reset_envs(ids.cpu().numpy())
    t4 = pc()
    rewards = {s: terms["r_total"][s][:, None] for s in SIDES}
    observations = self._observations()
    t5 = pc()
    out = (observations, rewards, dict.fromkeys(SIDES, terminated), dict.fromkeys(SIDES, truncated), info)
    t6 = pc()
    T.append((t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, any_done))
    return out


for a in acts:
    step(env, a)
T = [x for x in T[40:] if not x[-1]]
names = ["controls", "physics", "post_step", "info", "obs", "tail"]
print(n, len(T), {k: round(1e6 * statistics.median([x[i] for x in T]), 1) for i, k in enumerate(names)})
