"""Deterministic learning curve of one teacher run: evaluate its saved checkpoints and plot Train and Test New
r1 / r2 against the run's process CPU time.

The training window in metrics.csv samples the policy's exploration noise; a teacher is judged by its mean actions
(`bidexhd evaluate`), and the two can move apart: a residual teacher's window can rise while its deterministic
score falls (BENCHMARKS.md, session 15). Usage:

    .venv/bin/python benchmarks/checkpoint_curve.py RUN_DIR --out-dir DIR [--every 200] [--episodes 16] \
        [--baseline BASELINE_JSON]    # e.g. the replay's `bidexhd evaluate --baseline replay` JSON, drawn flat

Writes DIR/eval16_<run>_iterNNNN.json per checkpoint (kept: a rerun evaluates only the missing ones),
DIR/checkpoint_curve_<run>.csv and DIR/checkpoint_curve_<run>.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from bidexhd.algorithms.evaluation_file import write_evaluation
from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
from bidexhd.report.runs import read_metrics

COLUMNS = ("iteration", "cpu_s", "train_r1@0.1", "train_r2@0.1", "train_r2@0.05", "test_new_r1@0.1",
           "test_new_r2@0.1")


def checkpoints(run: Path, every: int) -> list[tuple[int, Path]]:
    found = sorted((int(re.search(r"iter_(\d+)", p.name).group(1)), p) for p in (run / "checkpoints").glob("iter_*.pt"))
    return [(i, p) for k, (i, p) in enumerate(found) if i % every == 0 or k == len(found) - 1]


def evaluate(checkpoint: Path, out: Path, episodes: int) -> None:
    """`bidexhd evaluate --checkpoint CHECKPOINT --nthread 1 --out OUT`, in this process."""
    write_evaluation(out, evaluate_checkpoint(checkpoint, episodes=episodes, nthread=1))


def row(iteration: int, cpu_s: float, result: dict) -> dict:
    train, new = result["splits"]["train"]["mean"], result["splits"]["test_new"]["mean"] or {}
    return {"iteration": iteration, "cpu_s": cpu_s, "train_r1@0.1": train["r1@0.1"], "train_r2@0.1": train["r2@0.1"],
            "train_r2@0.05": train["r2@0.05"], "test_new_r1@0.1": new.get("r1@0.1", float("nan")),
            "test_new_r2@0.1": new.get("r2@0.1", float("nan"))}


def plot(rows: list[dict], title: str, out: Path, baseline: dict | None = None) -> None:
    figure, axis = plt.subplots(figsize=(7, 4))
    if baseline is not None:
        axis.axhline(baseline["splits"]["train"]["mean"]["r2@0.1"], color="grey", linestyle="-.",
                     label="baseline train r2@0.1")
    minutes = [r["cpu_s"] / 60 for r in rows]
    for key, style in (("train_r1@0.1", "-o"), ("train_r2@0.1", "-s"), ("train_r2@0.05", "--s"),
                       ("test_new_r2@0.1", ":^")):
        axis.plot(minutes, [r[key] for r in rows], style, label=key.replace("_", " "))
    axis.set(xlabel="process CPU minutes", ylabel="deterministic score", ylim=(0, 1.02), title=title)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(out, dpi=100)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--out-dir", type=Path, required=True)
    parser.add_argument("--every", type=int, default=200, help="evaluate checkpoints whose iteration is a multiple")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--baseline", type=Path, default=None, help="an evaluation JSON drawn as a flat line")
    args = parser.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    metrics = read_metrics(args.run / "metrics.csv")
    cpu = dict(zip((int(i) for i in metrics["iteration"]), metrics["cpu_s"], strict=True))
    rows = []
    for iteration, checkpoint in checkpoints(args.run, args.every):
        out = args.out_dir / f"eval{args.episodes}_{args.run.name}_iter{iteration:04d}.json"
        if not out.exists():
            evaluate(checkpoint, out, args.episodes)
        rows.append(row(iteration, cpu.get(iteration, float("nan")), json.loads(out.read_text())))
        print(" ".join(f"{k}={rows[-1][k]:.3f}" if isinstance(rows[-1][k], float) else f"{k}={rows[-1][k]}"
                       for k in COLUMNS), flush=True)
    with open(args.out_dir / f"checkpoint_curve_{args.run.name}.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    baseline = json.loads(args.baseline.read_text()) if args.baseline else None
    plot(rows, args.run.name, args.out_dir / f"checkpoint_curve_{args.run.name}.png", baseline)


if __name__ == "__main__":
    main()
