"""`vgtraj extract`, `vgtraj roundtrip` and `vgtraj bench extract`."""

from __future__ import annotations

import argparse
import json

ROUNDTRIP_HELP = """\
Rasterize real scenes (each scene whole, not cut into clips), extract them, compare with the truth.

Visible parts: every ground-truth box is clipped to the frame; its visible share, centroid and size
are what a detection is compared with. Scored: every non-ego vehicle, pedestrian and cyclist with a
visible share >= --min-visible (default 0.25), reported together (the headline) and per visibility
bucket (by_visibility: full, ge_50 = [50 %, 100 %), lt_50 = [min, 50 %)) and per type (by_type).
Don't-care: type "other" and boxes below --min-visible. Any other detection is a false positive.
scored_fraction = scored boxes / non-ego boxes at least partly in the frame.
Matching: per frame, visible centres vs detected centres by Euclidean distance in ego-frame metres,
Hungarian assignment, gate --gate metres (default 1.0); continuing a track's previous pairing costs
one gate less. That one matching gives precision, recall, MOTA = 1 - (FN + FP + IDSW)/GT, id switches,
IDF1, position, size, speed (rel_vx: signed, along the ego heading) and acceleration errors.
Lights are scored when at least half the disc is in the frame. ego_speed_rmse_mps: the lights-based
ego speed against the true one. --lights-every M adds signals beside each ego path every M metres
(for scenes whose own signals never come into view; the output says lights_added).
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
    rt.add_argument("--min-visible", type=float, default=0.25,
                    help="smallest visible share of a box that is scored (default 0.25)")
    rt.add_argument("--lights-every", type=float, default=None, metavar="M",
                    help="add signals beside each ego path every M metres (validates lights and ego speed)")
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

    summary = run_roundtrip(args.inputs, args.config, args.gate, args.seed, args.failures, progress=not args.json,
                            min_visible=args.min_visible, lights_every_m=args.lights_every)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


def _bench(args) -> int:
    from vgtraj.extract.run import bench_extract

    print(json.dumps(bench_extract(args.shards, args.runs, args.max_clips, args.scenes), sort_keys=True))
    return 0
