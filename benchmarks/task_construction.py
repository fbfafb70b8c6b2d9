"""Task construction time per demonstration, cold and warm cache.

Usage: .venv/bin/python benchmarks/task_construction.py [--repeats 5] [--json]

"cold" builds the default task suite's demonstrations and object assets in an empty cache folder
(FK of the GRAB clips, pairing, CoACD where needed); "warm" repeats task construction with every
cache filled, which is what `bidexhd tasks build` costs after the first run. Reports medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ["BIDEXHD_CACHE"] = tempfile.mkdtemp(prefix="bidexhd-bench-")
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.datasets.task_suite import build_demonstrations, load_suite
    from bidexhd.tasks.builder import build_taskset

    definition = load_suite()
    start = time.perf_counter()
    demos, _ = build_demonstrations(definition, AssetRegistry(), show_progress=False)
    build_taskset(demos, definition.name, AssetRegistry(), show_progress=False)
    cold = time.perf_counter() - start
    warm = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        registry = AssetRegistry()  # fresh in-memory state: only the disk cache is warm
        demos, _ = build_demonstrations(definition, registry, show_progress=False)
        build_taskset(demos, definition.name, registry, show_progress=False)
        warm.append(time.perf_counter() - start)
    n = len(demos)
    result = {"demonstrations": n, "cold_total_s": cold, "cold_per_demo_s": cold / n,
              "warm_median_total_s": statistics.median(warm), "warm_median_per_demo_s": statistics.median(warm) / n,
              "warm_runs_s": warm, "target_per_demo_s": 0.5}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{n} demonstrations: cold {cold:.1f} s ({cold / n:.3f} s/demo), warm median "
              f"{result['warm_median_total_s']:.2f} s ({result['warm_median_per_demo_s']:.4f} s/demo; target <= 0.5)")


if __name__ == "__main__":
    main()
