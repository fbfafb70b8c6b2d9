"""Learning curves (r1, r2 at ε = 0.1 and mean reward) of teacher runs, against env steps and wall-clock.

Usage: .venv/bin/python benchmarks/plot_learning.py RUN_DIR [RUN_DIR ...] --out curve.png
Each RUN_DIR holds the `metrics.csv` that `bidexhd train teacher` writes.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read_metrics(run_dir: Path) -> dict[str, list[float]]:
    with open(run_dir / "metrics.csv") as handle:
        rows = list(csv.DictReader(handle))
    return {key: [float(row[key] or "nan") for row in rows] for key in rows[0]} if rows else {}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    figure, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in args.runs:
        metrics = read_metrics(run)
        if not metrics:
            continue
        steps = [s / 1e6 for s in metrics["env_steps"]]
        axes[0].plot(steps, metrics["r1@0.1"], label=run.name)
        axes[1].plot(steps, metrics["r2@0.1"], label=run.name)
        axes[2].plot([w / 60 for w in metrics["wall_s"]], metrics["mean_reward"], label=run.name)
    for axis, (title, xlabel) in zip(axes, [("Train r1 (ε = 0.1)", "env steps (M)"),
                                            ("Train r2 (ε = 0.1)", "env steps (M)"),
                                            ("mean reward per step (left + right)", "wall-clock (min)")],
                                     strict=True):
        axis.set_title(title)
        axis.set_xlabel(xlabel)
        axis.grid(alpha=0.3)
        axis.legend()
    axes[0].set_ylim(-0.02, 1.0)
    axes[1].set_ylim(-0.02, 1.0)
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
