"""Per-group Markdown table of teacher and baseline evaluations (BENCHMARKS.md, "Demonstration-guided teachers").

Usage: .venv/bin/python benchmarks/summarise_teachers.py EVAL_JSON [EVAL_JSON ...]
Each JSON is an `bidexhd evaluate` output (a teacher's, or a baseline's covering several groups). A cell is the
unweighted mean over the group's tasks of one split, r1 / r2, at ε 0.1 and 0.05, with the episode count.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def label(result: dict, path: Path) -> str:
    if result.get("policy") == "baseline":
        return f"{result['algo']} baseline" + (" (searched grasps)" if "+grasps" in result["action_mode"] else "")
    mode = result.get("action_mode", "absolute")
    return f"{result['algo'].upper()} {mode}, it. {result['iteration']} ({path.stem.removeprefix('eval16_')})"


def cell(rows: list[dict], eps: str) -> str:
    if not rows:
        return "--"
    r1 = sum(r[f"r1@{eps}"] for r in rows) / len(rows)
    r2 = sum(r[f"r2@{eps}"] for r in rows) / len(rows)
    return f"{r1:.3f} / {r2:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evaluations", nargs="+", type=Path)
    args = parser.parse_args()
    table: dict[tuple, dict[str, dict[str, list[dict]]]] = defaultdict(dict)
    for path in args.evaluations:
        result = json.loads(path.read_text())
        name = label(result, path)
        for split in ("train", "test_new"):
            for row in result["splits"][split]["tasks"]:
                table[tuple(row["group"])].setdefault(name, {"train": [], "test_new": []})[split].append(row)
    print("| group | policy | Train ε 0.1 | Train ε 0.05 | Test New ε 0.1 | episodes / task |")
    print("|---|---|---|---|---|---|")
    for group in sorted(table):
        for name, splits in sorted(table[group].items()):
            episodes = next((r["episodes"] for r in splits["train"]), "--")
            print(f"| ({', '.join(group)}) | {name} | {cell(splits['train'], '0.1')} | {cell(splits['train'], '0.05')} "
                  f"| {cell(splits['test_new'], '0.1')} | {episodes} |")


if __name__ == "__main__":
    main()
