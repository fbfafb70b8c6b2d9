"""Where a teacher's hands stop: palm and fingertip distances to the grasp centres, and each object's distance
to its reference, every 20 steps of a deterministic rollout of chosen tasks (the gate of r_lift is palm ≤ λ_w =
0.12 m and fingertip sum ≤ λ_ft = 0.48 m).

Usage: .venv/bin/python benchmarks/teacher_distances.py RUN_DIR --taskset /tmp/tasks.npz --task ID [--task ID ...]
"""

from __future__ import annotations

import argparse

import torch

from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.algorithms.teacher_pool import TeacherPool, TeacherRun
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import TaskSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--taskset", required=True)
    parser.add_argument("--task", action="append", required=True)
    parser.add_argument("--steps", type=int, default=160)
    args = parser.parse_args()
    torch.set_num_threads(1)
    path = resolve_checkpoint(args.run)
    payload = load_checkpoint(path)
    config = TeacherConfig.from_dict(payload["config"])
    taskset = TaskSet.load(args.taskset)
    env = BimanualEnv(taskset, len(args.task), nthread=1, config=config.env_config(),
                      tasks=[taskset.task(t) for t in args.task])
    policy = TeacherPool([TeacherRun(str(path), path, config, payload["modules"])], env).label
    obs, _ = env.reset(seed=0)
    print("rows: left hands of the tasks in order, then right hands; distances in m")
    for step in range(1, args.steps + 1):
        with torch.no_grad():
            obs, *_ = env.step(policy(obs))
        if step % 20 == 0:
            q = env.quantities()
            palm = torch.linalg.vector_norm(q["palm_pos"] - q["centre"], dim=1)
            tips = torch.linalg.vector_norm(q["fingertips"] - q["centre"][:, None], dim=2).sum(1)
            reference = torch.linalg.vector_norm(q["obj_pos"] - env.task_data.reference_pos, dim=1)
            print(f"step {step}: palm {palm.numpy().round(2)} tips {tips.numpy().round(2)} "
                  f"to reference {reference.numpy().round(2)} stage 2 {env.stages.stage2.numpy()}")
    env.close()


if __name__ == "__main__":
    main()
