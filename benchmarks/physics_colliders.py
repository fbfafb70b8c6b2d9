"""Raw physics throughput of the bimanual scene with primitive vs mesh hand colliders (`mujoco.rollout`).

Usage: .venv/bin/python benchmarks/physics_colliders.py [--taskset tasks/grab_default.npz] [--task 0]
           [--worlds 32] [--steps 200] [--threads 2] [--repeats 3] [--embodiment floating] [--json]

Two conditions per collider set, same worlds, threads and controls:
  air      hands at their start pose 25 cm above the table, random finger targets (few hand contacts);
  objects  palms first lowered to 3 cm above the tool's and the object's tops (settled single-threaded),
           then random finger targets: fingers and thumb keep hitting the objects (contact-rich).
Finger targets are uniform in the joint ranges, redrawn every 10 physics steps, different per world.
Reports median physics steps/s over `--repeats` runs (worlds × steps / wall time), mean contacts per
step (one world replayed with mj_step), and the primitive/mesh throughput ratio.
Build the task set first: `.venv/bin/bidexhd tasks build --out tasks/grab_default.npz`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mujoco
import numpy as np
from mujoco import rollout

from bidexhd.sim.scene import SceneConfig, build_scene
from bidexhd.tasks.taskset import TaskSet

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def start_state(scene, condition: str, tops: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(state, wrist/arm control) the benchmark starts from; `tops`: each side's object top above its origin."""
    model, data = scene.model, mujoco.MjData(scene.model)
    base = np.zeros(model.nu)
    if condition == "objects":
        if scene.config.embodiment != "floating":
            raise SystemExit("--embodiment arm supports only the 'air' condition")
        mujoco.mj_forward(model, data)
        for index in scene.sides.values():
            obj = scene.initial_qpos[index.object_qpos_adr: index.object_qpos_adr + 3]
            offset = obj - data.site_xpos[index.palm_site_id]
            # Palm centre 3 cm above the object's top: open fingers and the hanging thumb straddle it.
            base[index.actuator_ids[:3]] = offset + np.array([0.0, 0.0, tops[index.name] + 0.03])
        data.ctrl[:] = base
        for _ in range(300):
            mujoco.mj_step(model, data)
    state = np.zeros(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state, STATE)
    return state, base


def controls(scene, base: np.ndarray, worlds: int, steps: int, seed: int) -> np.ndarray:
    model, rng = scene.model, np.random.default_rng(seed)
    ctrl = np.tile(base, (worlds, steps, 1))
    for index in scene.sides.values():
        hand = index.actuator_ids[6:]
        low, high = model.actuator_ctrlrange[hand].T
        draws = rng.uniform(low, high, size=(worlds, -(-steps // 10), hand.size))
        ctrl[:, :, hand] = np.repeat(draws, 10, axis=1)[:, :steps]
    return ctrl


def mean_contacts(scene, state: np.ndarray, ctrl: np.ndarray) -> float:
    model, data = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_setState(model, data, state, STATE)
    counts = []
    for u in ctrl:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        counts.append(data.ncon)
    return float(np.mean(counts))


def measure(scene, condition: str, tops: dict[str, float], args) -> dict:
    state, base = start_state(scene, condition, tops)
    ctrl = controls(scene, base, args.worlds, args.steps, args.seed)
    datas = [mujoco.MjData(scene.model) for _ in range(args.threads)]
    times = []
    with rollout.Rollout(nthread=args.threads) as pool:
        pool.rollout(scene.model, datas, state, ctrl[:, :10])  # warm-up: thread start, arena growth
        for _ in range(args.repeats):
            start = time.perf_counter()
            pool.rollout(scene.model, datas, state, ctrl)
            times.append(time.perf_counter() - start)
    return {"steps_per_s": args.worlds * args.steps / statistics.median(times),
            "mean_contacts": mean_contacts(scene, state, ctrl[0]), "times_s": times}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", default="tasks/grab_default.npz")
    parser.add_argument("--task", type=int, default=0, help="index of the task whose tool and object are used")
    parser.add_argument("--worlds", type=int, default=32)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--embodiment", choices=["floating", "arm"], default="floating")
    parser.add_argument("--conditions", nargs="+", default=["air", "objects"], choices=["air", "objects"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    task = taskset.tasks[args.task]
    tool, obj = taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh]
    tops = {"right": float(np.vstack(tool.convex_pieces)[:, 2].max()),
            "left": float(np.vstack(obj.convex_pieces)[:, 2].max())}
    results: dict = {"task": task.task_id, "tool": task.tool_mesh, "object": task.object_mesh,
                     "worlds": args.worlds, "steps": args.steps, "threads": args.threads,
                     "embodiment": args.embodiment, "mujoco": mujoco.__version__, "conditions": {}}
    for condition in args.conditions:
        row = {}
        for colliders in ("primitive", "mesh"):
            config = SceneConfig(embodiment=args.embodiment, hand_colliders=colliders)
            row[colliders] = measure(build_scene(tool, obj, config), condition, tops, args)
        row["primitive_over_mesh"] = row["primitive"]["steps_per_s"] / row["mesh"]["steps_per_s"]
        results["conditions"][condition] = row
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"task {task.task_id} ({task.tool_mesh} + {task.object_mesh}), {args.embodiment}, {args.worlds} worlds "
          f"x {args.steps} steps, {args.threads} threads, median of {args.repeats}, MuJoCo {mujoco.__version__}")
    for condition, row in results["conditions"].items():
        cells = "  ".join(f"{c}: {row[c]['steps_per_s']:9,.0f} steps/s ({row[c]['mean_contacts']:.1f} contacts)"
                          for c in ("primitive", "mesh"))
        print(f"  {condition:8s} {cells}  ratio {row['primitive_over_mesh']:.2f}")


if __name__ == "__main__":
    main()
