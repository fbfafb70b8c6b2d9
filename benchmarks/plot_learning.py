"""Learning curves (r1, r2 at ε = 0.1 and mean reward) of training runs, against env steps and wall-clock.

Usage: .venv/bin/python benchmarks/plot_learning.py RUN_DIR [RUN_DIR ...] --out curve.png
Each RUN_DIR holds the `metrics.csv` that `bidexhd train teacher` writes. `bidexhd report` draws the same
figure (bidexhd.report.curves) inside its report.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bidexhd.report.curves import plot_curves
from bidexhd.report.runs import read_metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--x", choices=("env_steps", "cpu_s", "wall_s"), default="env_steps",
                        help="x axis of the r1/r2 panels (cpu_s: the run's process CPU seconds)")
    args = parser.parse_args()
    path = plot_curves([(run.name, read_metrics(run / "metrics.csv")) for run in args.runs], args.out, dpi=100,
                       x_axis=args.x)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
