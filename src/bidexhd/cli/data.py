"""`bidexhd data list|show|export`: look at and convert human demonstrations."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.cli.config_flags import add_config_flags, config_from_args, flag_names
from bidexhd.cli.output import print_json, print_table
from bidexhd.datasets.sources import SOURCE_ALIASES, SOURCES, SourceOptions, load_source, resolve_source
from bidexhd.demonstrations.format import Demonstration, load_demonstration, save_demonstration
from bidexhd.utils.progress import progress


def add_source_arguments(parser: argparse.ArgumentParser, default: str = "suite") -> None:
    """--source (one of the registered demonstration sources, or 'grab') and a flag per SourceOptions field,
    plus the deprecated `--source benchmark` and `--benchmark NAME` (now `suite`, `--suite NAME`)."""
    sources = "; ".join(f"{s.name}: {s.help} ({flag_names(s.options, {})})" for s in SOURCES.values())
    aliases = "; ".join(f"{old}: deprecated name of {new}" for old, new in SOURCE_ALIASES.items())
    parser.add_argument("--source", choices=(*SOURCES, "grab", *SOURCE_ALIASES), default=default,
                        help=f"where demonstrations come from: {sources}; grab: the raw single-hand clips; {aliases}")
    add_config_flags(parser, SourceOptions)
    add_suite_alias(parser)


class _DeprecatedSuiteFlag(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"warning: {option_string} is deprecated; use --suite", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_suite_alias(parser: argparse.ArgumentParser, dest: str = "suite") -> None:
    """`--benchmark NAME`: the deprecated spelling of `--suite NAME` (the same value, under `dest`)."""
    parser.add_argument("--benchmark", dest=dest, action=_DeprecatedSuiteFlag, default=argparse.SUPPRESS,
                        metavar="NAME", help="deprecated alias of --suite")


def source_options(args: argparse.Namespace) -> SourceOptions:
    return config_from_args(SourceOptions, args)


def source_name(args: argparse.Namespace) -> str:
    """The --source value, a deprecated alias replaced by the source it names."""
    name = resolve_source(args.source)
    if name != args.source:
        print(f"warning: --source {args.source} is deprecated; use --source {name}", file=sys.stderr)
    return name


def register(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser("data", help="list, show and export human demonstrations")
    commands = data.add_subparsers(dest="data_command", required=True)
    list_parser = commands.add_parser("list", help="list the demonstrations of a source")
    add_source_arguments(list_parser)
    list_parser.add_argument("--json", action="store_true", help="print JSON")
    list_parser.set_defaults(handler=list_command)
    show = commands.add_parser("show", help="summarise one demonstration file")
    show.add_argument("file", help="a demonstration .npz")
    show.add_argument("--taco-root", help="TACO root, to resolve taco: meshes")
    show.add_argument("--json", action="store_true", help="print JSON")
    show.set_defaults(handler=show_command)
    export = commands.add_parser("export", help="write demonstrations in the bidexhd .npz format")
    add_source_arguments(export, default="grab")
    export.add_argument("--clip", help="GRAB clip to export alone (source 'grab'), e.g. mug_lift")
    export.add_argument("--side", choices=("left", "right"), default="right",
                        help="hand that performs a single GRAB clip (left = mirrored)")
    export.add_argument("--out", required=True, help="output .npz (one clip) or folder")
    export.add_argument("--json", action="store_true", help="print JSON")
    export.set_defaults(handler=export_command)


def summarise(demo: Demonstration) -> dict:
    from bidexhd.datasets.task_suite import suite_of

    lift = {k: float(getattr(demo, f"{k}_pos")[:, 2].max() - getattr(demo, f"{k}_pos")[0, 2])
            for k in ("tool", "object")}
    return {"file": demo.path, "sequence": demo.name, "triplet": list(demo.triplet),
            "source": demo.meta["source"], "frames": demo.num_frames, "fps": demo.fps,
            "seconds": demo.num_frames / demo.fps, "tool_mesh": demo.meta["tool_mesh"],
            "object_mesh": demo.meta["object_mesh"], "suite": suite_of(demo.meta), "max_lift_m": lift,
            "meta": demo.meta,
            "has_keypoints21": demo.left_keypoints21 is not None}


def list_command(args: argparse.Namespace) -> int:
    registry = AssetRegistry(args.taco_root)
    if args.source == "grab":
        return _list_grab_clips(args, registry)
    name, demos, failures = load_source(source_name(args), source_options(args), registry, not args.json)
    rows = [summarise(d) for d in demos]
    if args.json:
        print_json({"name": name, "demonstrations": rows, "skipped": failures})
        return 0
    print_table(["sequence", "triplet", "frames", "seconds"],
                [[r["sequence"], r["triplet"], r["frames"], r["seconds"]] for r in rows])
    print(f"\n{len(rows)} demonstrations from '{name}', {len(failures)} skipped")
    for failure in failures:
        print(f"  skipped: {failure}")
    return 0


def _list_grab_clips(args: argparse.Namespace, registry: AssetRegistry) -> int:
    from bidexhd.datasets.grab import list_clips, load_clip
    from bidexhd.datasets.grab_quality import clip_quality

    rows = []
    for name in progress(list_clips(), "grab clips", not args.json):
        clip = load_clip(name)
        quality = clip_quality(clip, registry)
        rows.append({"clip": name, "object": clip.object_name, "verb": clip.verb, "frames": clip.num_frames,
                     "passes_filter": quality.passed, "share_held": quality.share_held,
                     "median_tip_distance_m": quality.median_tip_distance})
    if args.json:
        print_json({"clips": rows})
        return 0
    print_table(["clip", "object", "verb", "frames", "quality", "held"],
                [[r["clip"], r["object"], r["verb"], r["frames"], "pass" if r["passes_filter"] else "FAIL",
                  r["share_held"]] for r in rows])
    print(f"\n{sum(r['passes_filter'] for r in rows)}/{len(rows)} clips pass the quality filter")
    return 0


def show_command(args: argparse.Namespace) -> int:
    demo = load_demonstration(args.file, AssetRegistry(args.taco_root))
    summary = summarise(demo)
    if args.json:
        print_json(summary)
        return 0
    for key in ("file", "sequence", "triplet", "source", "frames", "fps", "seconds", "tool_mesh",
                "object_mesh", "max_lift_m", "has_keypoints21"):
        print(f"{key:>16}: {summary[key]}")
    for key in ("license", "mirrored", "idle_note"):
        if key in demo.meta:
            print(f"{key:>16}: {demo.meta[key]}")
    if summary["suite"] is not None:
        print(f"{'suite':>16}: {summary['suite']}")
    for key, value in demo.arrays().items():
        print(f"{key:>16}: shape {value.shape}, range [{value.min():.3f}, {value.max():.3f}]")
    return 0


def export_command(args: argparse.Namespace) -> int:
    registry = AssetRegistry(args.taco_root)
    out = Path(args.out)
    if args.source == "grab" and args.clip:
        written = [_export_clip(args.clip, args.side, out, registry)]
    else:
        source = "suite" if args.source == "grab" else source_name(args)
        _, demos, failures = load_source(source, source_options(args), registry, not args.json)
        for failure in failures:
            print(f"skipped: {failure}")
        written = [save_demonstration(d, out / f"{_file_stem(d)}.npz", registry)
                   for d in progress(demos, "exporting", not args.json)]
    if args.json:
        print_json({"written": [str(p) for p in written]})
    else:
        print(f"wrote {len(written)} demonstration(s) to {out}")
    return 0


def _export_clip(clip_name: str, side: str, out: Path, registry: AssetRegistry) -> Path:
    from bidexhd.datasets.grab import load_clip
    from bidexhd.datasets.grab_pairs import frozen, pair_clips

    clip = load_clip(clip_name)
    right, left = (clip, frozen(clip)) if side == "right" else (frozen(clip), clip)
    demo, _ = pair_clips(right, left, registry)
    return save_demonstration(demo, out if out.suffix == ".npz" else out / f"{clip_name}_{side}.npz", registry)


def _file_stem(demo: Demonstration) -> str:
    return "".join(c if c.isalnum() or c in "-_+." else "_" for c in demo.name)

