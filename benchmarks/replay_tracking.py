"""Where the zero-residual replay of the reference hands loses its objects: per task, one episode from the true start
(true physics, the evaluation's reset noise), the step of the stage switch, the share of the tracked segment with both
objects within 0.1 m of their targets, and how far wrist and fingers trail their commanded joints; a JSON with the
rows and their mean. Also the census of gimbal lock: per task and side, the closest the reference's wrist hinges come
to the lock (π/2 − max |middle angle|, on the hinge axes the env runs). `--trace N` prints, every N control steps,
each object's position error (cm, world x/y/z) to its target: x̂_0 before the stage switch, x̂_t after it.

Usage: .venv/bin/python benchmarks/replay_tracking.py TASKSET --group "(pour, vessel, vessel)" [--split train]
           [--env reference.grasp_search.enabled=true ...] [--trace 15] [--out replay.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from bidexhd.algorithms.evaluate_baseline import baseline_env_config, zero_actions
from bidexhd.cli.output import parse_group
from bidexhd.sim import leap_constants as leap
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import apply_overrides
from bidexhd.sim.wrist_chart import hinge_rotation, lock_distance
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.overrides import parse_overrides

EPS = 0.1


def lock_margins(env: BimanualEnv, i: int) -> list[float]:
    """Per side: the closest env i's reference (stage 1 and tracked rows) comes to its chart's gimbal lock (rad)."""
    ref, n, out = env.reference, env.num_envs, []
    for s in range(2):
        rows = np.concatenate([ref.stage1_pose[s * n + i, : int(ref.stage1_length[i])].numpy(),
                               ref.track_pose[s * n + i, : int(ref.track_length[i])].numpy()])
        chart = env.wrist_charts[i, s]
        rotations = np.stack([hinge_rotation(r[3:leap.WRIST_DOF], chart) for r in rows])
        out.append(float(lock_distance(rotations, chart[None])[0]))
    return out


def run(taskset: TaskSet, tasks, overrides: list[str], trace: int = 0) -> list[dict]:
    config = apply_overrides(baseline_env_config("replay"), parse_overrides(overrides))
    env = BimanualEnv(taskset, len(tasks), nthread=1, config=config, tasks=tasks)
    n, zeros = env.num_envs, zero_actions(env)
    qpos_index = env._qpos_index.numpy()
    env.reset(seed=0)
    stage2, within, wrist_lag, finger_lag, errors = [], [], [], [], []
    done = np.zeros(n, bool)
    for _ in range(env.max_episode_length):
        _, _, terminated, truncated, _ = env.step(zeros)
        q = env.quantities()
        index = torch.cat([env.stages.tracking_index(env.task_data.track_length)] * 2)
        target = env.task_data.track_pos[env._rows, index]
        error_vectors = (q["obj_pos"] - target).numpy().reshape(2, n, 3)
        distance = np.linalg.norm(error_vectors, axis=2)
        errors.append(np.where(done[None, :, None], np.nan, error_vectors))
        stage2.append(env.stages.stage2.numpy() & ~done)
        within.append((distance < EPS).all(axis=0))
        error = np.abs(env.physics.qpos[:, qpos_index] - env.targets.numpy()).reshape(n, 2, -1)
        wrist_lag.append(np.where(done[:, None], np.nan, error[:, :, 3:leap.WRIST_DOF].max(axis=2)))
        finger_lag.append(np.where(done[:, None], np.nan, error[:, :, leap.WRIST_DOF:].max(axis=2)))
        done |= (terminated["left"] | truncated["left"]).numpy().ravel()
        if done.all():
            break
    stage2, within = np.array(stage2), np.array(within)
    wrist_lag, finger_lag = np.array(wrist_lag), np.array(finger_lag)
    rows = []
    for i, task in enumerate(tasks):
        tracked = np.nonzero(stage2[:, i])[0]
        steps = int(env.task_data.track_length[i] - 1) * int(env.task_data.tracking_frequency[i]) + 1
        rows.append({"task_id": task.task_id, "switch_step": int(tracked[0]) if len(tracked) else None,
                     "tracked_share": float(within[tracked, i].sum() / steps) if len(tracked) else 0.0,
                     "wrist_lag_max_rad": np.nanmax(wrist_lag[:, i], axis=0).round(3).tolist(),
                     "finger_lag_max_rad": np.nanmax(finger_lag[:, i], axis=0).round(3).tolist(),
                     "lock_margin_rad": np.round(lock_margins(env, i), 3).tolist(),
                     "chart_turned": [bool(not np.allclose(c, np.eye(3))) for c in env.wrist_charts[i]]})
    env.close()
    if trace:
        print_trace(tasks, np.array(errors), stage2, trace)
    return rows


def print_trace(tasks, errors: np.ndarray, stage2: np.ndarray, every: int) -> None:
    """errors: (steps, 2, tasks, 3), the target object's (left) and the tool's (right) error; NaN once done."""
    for i, task in enumerate(tasks):
        print(task.task_id)
        for t in range(0, len(errors), every):
            if np.isnan(errors[t, 0, i]).any():
                break
            tool, target = errors[t, 1, i] * 100, errors[t, 0, i] * 100
            print(f"  step {t:4d} stage {1 + int(stage2[t, i] or stage2[: t + 1, i].any())}  tool "
                  f"{np.round(tool, 1)} |{np.linalg.norm(tool):5.1f}|  target object {np.round(target, 1)} "
                  f"|{np.linalg.norm(target):5.1f}| cm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("taskset")
    parser.add_argument("--group", type=parse_group, required=True)
    parser.add_argument("--split", default="train")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--trace", type=int, default=0, metavar="N",
                        help="print each object's position error every N control steps")
    parser.add_argument("--out")
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    tasks = taskset.select(args.group, args.split)
    if not tasks:
        raise SystemExit(f"{args.taskset}: group {args.group} has no valid {args.split} task")
    start = time.process_time()
    rows = run(taskset, tasks, args.env, args.trace)
    result = {"group": list(args.group), "split": args.split, "env": args.env, "eps": EPS, "tasks": rows,
              "mean_tracked_share": float(np.mean([r["tracked_share"] for r in rows])),
              "switched": sum(r["switch_step"] is not None for r in rows), "cpu_s": time.process_time() - start}
    for r in rows:
        print(f"{r['task_id']:45s} switch {r['switch_step']}  tracked {r['tracked_share']:.2f}  wrist lag "
              f"{r['wrist_lag_max_rad']}  lock margin {r['lock_margin_rad']}  charted {r['chart_turned']}")
    print(f"mean tracked share {result['mean_tracked_share']:.3f}, switched {result['switched']}/{len(rows)}, "
          f"{result['cpu_s']:.0f} CPU-s (reference building included)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
