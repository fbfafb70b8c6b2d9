"""Per-category Markdown table of students, BC and their teachers (BENCHMARKS.md, "Students from the assisted
teachers"), with the share of the teachers' Train r2 each student keeps.

Usage: .venv/bin/python benchmarks/summarise_students.py EVAL_JSON [EVAL_JSON ...]
Each JSON is a `bidexhd evaluate` output: a teacher's (one group), a student's or a BC policy's (one category), or a
baseline's (`bidexhd evaluate --baseline hold|replay`, of one group or all: every task counts in its own category, and
the category's groups pool into one row). Only categories with a learned policy or teacher get rows.
A cell is the unweighted mean over the category's tasks of one split, r1 / r2 at ε 0.1. The teachers' cell pools
the tasks of every teacher of the category; the "kept" column is the policy's Train r2 over the teachers'.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

SPLITS = ("train", "test_comb", "test_new")


def label(result: dict) -> str:
    if result["policy"] == "baseline":
        return f"{result['algo']} baseline"
    if result["policy"] == "teacher":
        return f"teachers ({result['algo'].upper()})"
    if result["policy"] == "student":
        return f"DAgger student, K = {result['k_future']}"
    return f"{result['algo'].upper()}, K = {result['k_future']}"


def mean(rows: list[dict], key: str) -> float | None:
    return sum(r[key] for r in rows) / len(rows) if rows else None


def cell(rows: list[dict]) -> str:
    return "--" if not rows else f"{mean(rows, 'r1@0.1'):.3f} / {mean(rows, 'r2@0.1'):.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evaluations", nargs="+", type=Path)
    args = parser.parse_args()
    table: dict[str, dict[str, dict[str, list[dict]]]] = defaultdict(dict)
    points: dict[tuple[str, str], list[str]] = defaultdict(list)
    for path in args.evaluations:
        result = json.loads(path.read_text())
        name = label(result)
        trained = f"{result['iteration']} it., {result['env_steps']:,} steps" if result["policy"] != "baseline" else "–"
        for split in SPLITS:
            for task in result["splits"][split]["tasks"]:  # by the task's own category: a baseline may span all
                category = task["group"][0]
                table[category].setdefault(name, {s: [] for s in SPLITS})[split].append(task)
                if trained not in points[category, name]:
                    points[category, name].append(trained)
    learned_categories = {c for c, policies in table.items() if any(not n.endswith("baseline") for n in policies)}
    print("| category | policy | Train | Test Comb | Test New | Train r2 kept | trained |")
    print("|---|---|---|---|---|---|---|")
    for category in sorted(learned_categories):
        teachers = next((rows for name, rows in table[category].items() if name.startswith("teachers")), None)
        teacher_r2 = mean(teachers["train"], "r2@0.1") if teachers else None
        for name, rows in sorted(table[category].items(), key=lambda item: not item[0].startswith("teachers")):
            r2 = mean(rows["train"], "r2@0.1")
            learned = not name.startswith("teachers") and not name.endswith("baseline")
            kept = f"{r2 / teacher_r2:.0%}" if learned and teacher_r2 and r2 is not None else ""
            print(f"| {category} | {name} | {' | '.join(cell(rows[s]) for s in SPLITS)} | {kept} "
                  f"| {'; '.join(points[category, name])} |")


if __name__ == "__main__":
    main()
