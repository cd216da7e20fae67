"""`vgtraj extract`, `vgtraj roundtrip` and `vgtraj bench extract`."""

from __future__ import annotations

import argparse
import json

ROUNDTRIP_HELP = """\
Rasterize real scenes (each scene whole, not cut into clips), extract them, compare with the truth.

Matching: per frame, ground-truth box centres vs detected centres by Euclidean distance in ego-frame
metres, Hungarian assignment, gate --gate metres (default 1.0).
Border rule: only ground-truth boxes fully inside the frame are scored; detections matched to a box
cut by the border (or whose centre lies inside such a box), and to agents of type "other", are
ignored. Lights are scored when their disc is fully inside the frame.
Headline figures are over non-ego vehicles; by_type repeats them for pedestrians, cyclists and the
ego. MOTA / IDF1 / id switches from py-motmetrics. Speed/acceleration errors compare each matched
detection's relative speed / acceleration with the same Savitzky-Golay dynamics on the truth.
"""


def register(commands, bench) -> None:
    ex = commands.add_parser(
        "extract", help="detect, track and measure every object in clip shards -> Parquet tables",
        description="Per clip, write DIR/<clip>.tracks.parquet and DIR/<clip>.lights.parquet (format: "
                    "vgtraj/extract/tables.py). Works the same on real and generated shards.")
    ex.add_argument("shards", nargs="+", metavar="SHARDS", help="shard files, folders or globs")
    ex.add_argument("--out", required=True, help="output folder for the tables")
    ex.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    ex.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    ex.set_defaults(func=_extract)

    rt = commands.add_parser("roundtrip", help="extraction accuracy on real scenes (rasterize -> extract -> "
                             "compare with truth)", description=ROUNDTRIP_HELP,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    rt.add_argument("inputs", nargs="+", metavar="INPUT", help="WOMD TFRecords / ScenarioNet pickles or folders")
    rt.add_argument("--config", default="paper", help="raster preset or YAML (default: paper)")
    rt.add_argument("--gate", type=float, default=1.0, help="matching gate in metres (default 1.0)")
    rt.add_argument("--seed", type=int, default=0, help="agent colour seed (default 0)")
    rt.add_argument("--failures", default=None, metavar="DIR",
                    help="save frame strips of missed / false detections as PNGs here")
    rt.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    rt.set_defaults(func=_roundtrip)

    b = bench.add_parser("extract", help="extraction throughput in one process (frames/s, JSON)")
    b.add_argument("--shards", nargs="+", default=None,
                   help="clip shards to extract (default: the built-in synthetic traffic clips)")
    b.add_argument("--scenes", nargs="+", default=None,
                   help="rasterize these real scenes (paper preset, each whole) and extract those instead")
    b.add_argument("--runs", type=int, default=5, help="timed runs; the median is reported (default 5)")
    b.add_argument("--max-clips", type=int, default=32, help="clips loaded from --shards (default 32)")
    b.add_argument("--json", action="store_true", help="JSON output (always on; kept for symmetry)")
    b.set_defaults(func=_bench)


def _extract(args) -> int:
    from vgtraj.extract.run import extract_shards

    summary = extract_shards(args.shards, args.out, workers=args.workers)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"extracted {summary['clips']} clips ({summary['frames']} frames) into {args.out}: "
              + ", ".join(f"{k} {summary[k]}" for k in ("ego", "agent", "light", "unknown", "noise_blobs"))
              + (f"; {summary['skipped']} clips skipped" if summary["skipped"] else ""))
    return 0


def _roundtrip(args) -> int:
    from vgtraj.metrics.roundtrip import run_roundtrip

    summary = run_roundtrip(args.inputs, args.config, args.gate, args.seed, args.failures, progress=not args.json)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


def _bench(args) -> int:
    from vgtraj.extract.run import bench_extract

    print(json.dumps(bench_extract(args.shards, args.runs, args.max_clips, args.scenes), sort_keys=True))
    return 0
