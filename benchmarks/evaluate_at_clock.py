"""Evaluate a teacher checkpoint with another tracking clock f (control steps per demonstration frame) than the one
it trained with, everything else as `bidexhd evaluate` does it (deterministic, every split, the true physics).

f = 1 replays 50 fps GRAB data in real time at 50 Hz control (our default); f = 2 replays it 2× slower, the nearest
integer clock to the public BiDexHD code's 1.5× (one 30 fps frame per 3 steps at 60 Hz). The JSON is the evaluate
schema plus "tracking_f" (the clock it ran at) and "trained_f" (the run's, null: the data-rate default).

Usage: .venv/bin/python benchmarks/evaluate_at_clock.py RUN_DIR --f 1 --out EVAL.json [--episodes 16] [--nthread 1]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
from bidexhd.algorithms.evaluate import evaluate_teacher


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--f", type=int, required=True, help="control steps per demonstration frame")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--nthread", type=int, default=1)
    args = parser.parse_args()
    if args.f < 1:
        parser.error("--f must be at least 1")
    path = resolve_checkpoint(args.run)
    payload = load_checkpoint(path)
    overrides = payload["config"].setdefault("env_overrides", {})
    trained = overrides.get("f")
    overrides["f"] = args.f
    result = evaluate_teacher(path, payload, episodes=args.episodes, nthread=args.nthread)
    result.update(tracking_f=args.f, trained_f=trained)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
