"""`--net`: an MLP given as a preset name or as comma-separated widths."""

from __future__ import annotations

import argparse


def parse_net(text: str, presets: dict[str, tuple[int, ...]] | None = None) -> tuple[int, ...]:
    """A preset ('paper' | 'cpu' | 'tiny' of the teachers, unless other `presets` are given) or comma-separated
    widths such as '256,128'."""
    from bidexhd.algorithms.teacher_config import NET_PRESETS

    presets = NET_PRESETS if presets is None else presets
    if text in presets:
        return presets[text]
    try:
        sizes = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--net '{text}': a preset ({', '.join(presets)}) or widths "
                                         "like 256,128") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"--net '{text}': widths must be positive")
    return sizes


def parse_student_net(text: str) -> tuple[int, ...]:
    """'paper' | 'cpu' | 'tiny' (the student head presets) or comma-separated widths such as '256,128'."""
    from bidexhd.algorithms.student_config import STUDENT_NETS

    return parse_net(text, STUDENT_NETS)
