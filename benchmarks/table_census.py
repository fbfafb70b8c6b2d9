"""How deep the placed human grasps put the hands into the table: per task and side, the smallest signed distance from
the hand's collision geoms to the table top with the palm on its placed grasp (the human's palm relative to the
object at the reference frame, put on the object's simulated start pose) and the retargeted fingers of that frame
(kinematics only; negative: inside the table). Prints one row per task and writes a JSON.

Usage: .venv/bin/python benchmarks/table_census.py TASKSET [--split train] [--out census.json]
"""

from __future__ import annotations

import argparse
import json

from bidexhd.sim import leap_constants as leap
from bidexhd.sim import reference_hands as rh
from bidexhd.sim import reference_poses as poses
from bidexhd.sim.retarget import Retargeter
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.table_clearance import TableClearance
from bidexhd.tasks.taskset import TaskSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("taskset")
    parser.add_argument("--split", default="train")
    parser.add_argument("--out")
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    rows = []
    for task in [t for t in taskset.tasks if t.valid and t.split == args.split]:
        scene = build_scenes(taskset, tasks=[task])[0]
        retargeter = Retargeter(scene, rh.ReferenceConfig().retarget)
        joints = retargeter.retarget(task).joints
        solver, g, clearance = poses.WristSolver(scene, retargeter), task.reference, {}
        for side in leap.SIDES:
            placed = poses.placed_palm(scene, task, side, joints[side], solver)
            wrist = solver.solve(side, placed, joints[side][g, : leap.WRIST_DOF])
            clearance[side] = TableClearance(scene, side).clearance(wrist, joints[side][g, leap.WRIST_DOF:])
        rows.append({"task_id": task.task_id, "group": str(task.group), "clearance_m": clearance})
        print(f"{task.task_id:45s} {task.group!s:32s} "
              + "  ".join(f"{s} {100 * c:6.1f} cm" for s, c in clearance.items()), flush=True)
    inside = [min(r["clearance_m"].values()) for r in rows if min(r["clearance_m"].values()) < 0]
    print(f"{len(inside)} of {len(rows)} tasks put a hand into the table"
          + (f", {-100 * max(inside):.1f}–{-100 * min(inside):.1f} cm deep" if inside else ""))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"split": args.split, "tasks": rows, "inside": len(inside)}, f, indent=1)


if __name__ == "__main__":
    main()
