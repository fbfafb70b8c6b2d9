"""What the teacher's optimizer costs: the same IPPO training with skrl's per-tensor Adam loop and with torch's fused
Adam (`TeacherConfig.fused_optimizer`), run alternately, in process CPU seconds per iteration.

Each run trains a fresh teacher for `--iterations` iterations (64 envs, `cpu` net, one MuJoCo and one torch thread,
the protocol of the teacher benchmarks) and reads the CPU time between its first and last metrics rows, so start-up
is left out. Prints every run and, per setting, the median and the ratio of the medians.

Usage: .venv/bin/python benchmarks/teacher_update.py [--taskset T] [--group "(pour, vessel, vessel)"]
           [--iterations 40] [--repeats 3]
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
from pathlib import Path

import torch

from bidexhd.algorithms.teacher_config import NET_PRESETS, TeacherConfig
from bidexhd.algorithms.train_teacher import train_teacher
from bidexhd.cli.output import parse_group


def cpu_per_iteration(fused: bool, args: argparse.Namespace) -> float:
    config = TeacherConfig(algo="ippo", taskset=args.taskset, group=parse_group(args.group), num_envs=64, nthread=1,
                           iterations=args.iterations, hidden_sizes=NET_PRESETS["cpu"], checkpoint_interval=10**6,
                           torch_threads=1, fused_optimizer=fused)
    with tempfile.TemporaryDirectory() as run_dir:
        train_teacher(config, run_dir, show_progress=False)
        rows = list(csv.DictReader((Path(run_dir) / "metrics.csv").open()))
    return (float(rows[-1]["cpu_s"]) - float(rows[0]["cpu_s"])) / (len(rows) - 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taskset", default="tasks/grab_validated.npz")
    parser.add_argument("--group", default="(pour, vessel, vessel)")
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs: dict[bool, list[float]] = {False: [], True: []}
    for repeat in range(args.repeats):
        for fused in (False, True):
            runs[fused].append(cpu_per_iteration(fused, args))
            print(f"run {repeat + 1}, {'fused' if fused else 'loop'}: {runs[fused][-1]:.3f} CPU-s per iteration",
                  flush=True)
    loop, fused = statistics.median(runs[False]), statistics.median(runs[True])
    print(f"median CPU-s per iteration: loop {loop:.3f}, fused {fused:.3f}; fused / loop {fused / loop:.3f}")


if __name__ == "__main__":
    main()
