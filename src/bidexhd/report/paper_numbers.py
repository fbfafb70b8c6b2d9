"""The paper's published numbers (/work/shared/paper/bidexhd.tex, arXiv 2410.02477), with the table they come from.

All are the paper's TACO task suite (141 tasks: 94 Train, 9 Test Comb, 38 Test New), ε_succ = ε_track = 0.1 unless
the table varies ε. Values in %, in the order Train r1, Train r2, Test Comb r1, Test Comb r2, Test New r1,
Test New r2. Tables are numbered in the order of their captions in the tex: Table 1 `tab:main-results`,
Table 2 `tab:K`, Table 3 `tab:eps`, Table 4 `tab:task-composition`.
"""

from __future__ import annotations

LABEL = "paper, TACO, 141 tasks"

TABLE1_SOURCE = "Table 1 (tab:main-results)"
TABLE1 = {
    "BiDexHD-PPO": (90.55, 53.88, 78.74, 36.99, 81.42, 26.24),
    "BiDexHD-IPPO (w/o stage-1)": (25.00, 17.52, 24.80, 18.10, 19.85, 8.51),
    "BiDexHD-IPPO (w/o gc)": (90.53, 66.39, 91.47, 52.11, 77.03, 22.63),
    "BiDexHD-IPPO (w/o bonus)": (97.67, 66.65, 98.01, 59.76, 77.96, 17.52),
    "BiDexHD-IPPO": (98.71, 78.18, 98.37, 59.94, 75.48, 21.34),
    "BC": (0.00, 0.00, 0.00, 0.00, 0.00, 0.00),
    "BiDexHD-PPO+DAgger": (95.35, 55.82, 76.75, 30.42, 86.34, 30.00),
    "BiDexHD-IPPO+DAgger": (99.38, 74.59, 92.85, 48.43, 94.79, 53.71),
}
"""Rows of Table 1 by the report's row names (+DAgger: K = 5)."""

K_SOURCE = "Table 2 (tab:K), BiDexHD-IPPO+DAgger, ε = 0.1"
K = {
    0: (98.01, 72.09, 94.36, 46.64, 93.96, 49.27),
    1: (98.81, 75.40, 92.11, 49.02, 94.67, 51.00),
    2: (98.71, 75.01, 93.26, 48.60, 94.38, 50.39),
    5: (99.38, 74.59, 92.85, 48.43, 94.79, 53.71),
}

EPSILON_SOURCE = "Table 3 (tab:eps), BiDexHD-IPPO+DAgger, K = 5"
EPSILON = {
    0.05: (96.87, 52.58, 49.30, 13.02, 79.56, 17.19),
    0.075: (98.27, 66.19, 77.74, 24.56, 88.11, 37.62),
    0.1: (99.38, 74.59, 92.85, 48.43, 94.79, 53.71),
}

TASKS_SOURCE = "Table 4 (tab:task-composition)"
TASKS = {"train": 94, "test_comb": 9, "test_new": 38}
"""Tasks per split; the paper does not state its evaluation episodes per task."""


def cells(values: tuple[float, ...]) -> list[str]:
    """A paper row as report cells: the six values, then each split's task count."""
    return [f"{v:.2f}" for v in values] + [f"{n} tasks" for n in TASKS.values()]
