"""Learning curves (matplotlib, Agg): Train r1 and r2 at one ε against env steps, mean reward against wall-clock."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: no display on CI or training machines
import matplotlib.pyplot as plt

Curves = dict[str, list[float]]
X_AXES = {"env_steps": ("env steps (M)", 1e6), "cpu_s": ("process CPU time (min)", 60.0),
          "wall_s": ("wall-clock (min)", 60.0)}


def plot_curves(runs: Sequence[tuple[str, Curves]], out: str | Path, epsilon: float = 0.1,
                title: str | None = None, dpi: int = 80, x_axis: str = "env_steps") -> Path:
    """One PNG of the runs' metrics.csv columns; `runs` are (label, columns) pairs, runs without rows are left out.
    r1 and r2 are drawn against `x_axis` (a key of X_AXES); the reward panel appears when some run logs
    `mean_reward` (teachers do; students may not)."""
    if x_axis not in X_AXES:
        raise ValueError(f"x_axis '{x_axis}' is not one of {', '.join(X_AXES)}")
    x_label, x_scale = X_AXES[x_axis]
    runs = [(label, m) for label, m in runs if m.get(x_axis)]
    if not runs:
        raise ValueError(f"{out}: no run with metrics rows to plot")
    with_reward = any("mean_reward" in m for _, m in runs)
    figure, axes = plt.subplots(1, 3 if with_reward else 2, figsize=(13 if with_reward else 9, 3.4), squeeze=False)
    axes = axes[0]
    panels = [(f"Train r1 (ε = {epsilon:g})", x_label), (f"Train r2 (ε = {epsilon:g})", x_label)]
    for label, metrics in runs:
        steps = [s / x_scale for s in metrics[x_axis]]
        for axis, metric in zip(axes[:2], ("r1", "r2"), strict=True):
            axis.plot(steps, metrics.get(f"{metric}@{epsilon:g}", [float("nan")] * len(steps)), label=label)
        if with_reward and "mean_reward" in metrics:
            axes[2].plot([w / 60 for w in metrics["wall_s"]], metrics["mean_reward"], label=label)
    if with_reward:
        panels.append(("mean reward per step (left + right)", "wall-clock (min)"))
    for axis, (panel_title, xlabel) in zip(axes, panels, strict=True):
        axis.set_title(panel_title, fontsize=10)
        axis.set_xlabel(xlabel)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    for axis in axes[:2]:
        axis.set_ylim(-0.02, 1.02)
    if title:
        figure.suptitle(title, fontsize=11)
    figure.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=dpi)
    plt.close(figure)
    return out
