"""Cost of building one task's reference hands (uncached), with and without the grasp search.

Usage (run it under two source trees alternately to compare versions side by side):

    PYTHONPATH=<src> .venv/bin/python benchmarks/reference_build.py tasks/grab_validated.npz \
        --task grab/mug_lift+elephant_lift [--search] [--json]

Prints process CPU seconds (all threads) and wall seconds of `build_reference`, and a checksum of the arrays so
that two versions can be seen to build the same reference.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time

from bidexhd.sim.grasp_search import GraspSearchConfig
from bidexhd.sim.reference_hands import ReferenceConfig, build_reference
from bidexhd.sim.scene import build_scenes
from bidexhd.tasks.taskset import TaskSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("taskset")
    parser.add_argument("--task", required=True)
    parser.add_argument("--search", action="store_true", help="preshape approach + grasp search (32 × 2 replays)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    taskset = TaskSet.load(args.taskset)
    task = next(t for t in taskset.tasks if t.task_id == args.task)
    scene = build_scenes(taskset, tasks=[task])[0]
    config = (ReferenceConfig(grasp_approach="preshape", grasp_search=GraspSearchConfig(enabled=True))
              if args.search else ReferenceConfig())
    cpu, wall = time.process_time(), time.perf_counter()
    reference = build_reference(scene, task, config)
    result = {"task": task.task_id, "search": args.search, "cpu_s": time.process_time() - cpu,
              "wall_s": time.perf_counter() - wall, "valid": reference.valid,
              "sha256": hashlib.sha256(reference.stage1.tobytes() + reference.track.tobytes()).hexdigest()[:16]}
    print(json.dumps(result) if args.json else " ".join(f"{k}={v}" for k, v in result.items()))


if __name__ == "__main__":
    main()
