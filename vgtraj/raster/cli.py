"""Commands of the rasterizer stage: rasterize, info, preview, bench raster."""

from __future__ import annotations

import json
import shlex
import sys


def register(commands, bench) -> None:
    p = commands.add_parser(
        "rasterize", help="scenes -> WebDataset shards of BEV clips (resumable)",
        description="Cut scenes (WOMD TFRecords, ScenarioNet/SUMO pickles, or folders of them) into clips, "
                    "render them as ego-centred BEV videos and write shards of a fixed number of clips. "
                    "Rerunning the same command resumes: finished shards are kept, partial ones redone.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="scene files or folders")
    p.add_argument("--out", required=True, help="output folder for shards, manifest.json and DATA_CARD.md")
    p.add_argument("--config", default="paper", help="raster preset name or YAML path (default: paper)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--max-clips", type=int, default=None, help="at most this many clips (over all parts)")
    p.add_argument("--turn-fraction", type=float, default=None,
                   help="target share of turning clips (default from the config: 0.4; negative: natural mix)")
    p.add_argument("--turn-balance", choices=("oversample", "undersample", "off"), default=None,
                   help="reach the share by repeating turning windows (oversample: every window kept), by dropping "
                        "straight ones (undersample), or not at all (default from the config: oversample)")
    p.add_argument("--stride", type=float, default=None, help="seconds between window starts (default from config)")
    p.add_argument("--min-seconds", type=float, default=None, help="drop scenes shorter than this")
    p.add_argument("--part", default="0/1",
                   help="i/n with 0 <= i < n: build the i-th of n slices of the input files into the same --out "
                        "(e.g. $SLURM_ARRAY_TASK_ID/$N); the last part to finish writes manifest.json (default 0/1)")
    p.add_argument("--clips-per-shard", type=int, default=64,
                   help="at most this many clips per shard, cut between scenes where possible and never between "
                        "a window and its repeats (default 64)")
    p.add_argument("--seed", type=int, default=0, help="seed for turn sampling and agent colours")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_rasterize)

    p = commands.add_parser("info", help="summarise shards (clips, frames, size, fps, truth)")
    p.add_argument("shards", nargs="+", metavar="SHARDS", help="shard files, folders, globs or brace patterns")
    p.add_argument("--json", action="store_true", help="one JSON line")
    p.set_defaults(func=cmd_info)

    p = commands.add_parser("preview", help="grid of clips as GIF or MP4 (nearest-neighbour upscale)")
    p.add_argument("shards", nargs="+", metavar="SHARDS")
    p.add_argument("--out", required=True, help="FILE.gif or FILE.mp4")
    p.add_argument("--clips", type=int, default=16, help="number of clips in the grid (default 16)")
    p.add_argument("--scale", type=int, default=4, help="upscale factor (default 4)")
    p.set_defaults(func=cmd_preview)

    p = bench.add_parser("raster", help="whole build, rendering alone and a naive renderer in one process: "
                                        "frames/s (JSON)")
    p.add_argument("--scenes", nargs="*", default=None,
                   help="scene files/folders (default: $VGTRAJ_REAL_DATA, else cached SUMO scenes)")
    p.add_argument("--config", default="paper", help="raster preset or YAML (default: paper)")
    p.add_argument("--runs", type=int, default=5, help="runs; the median is reported (default 5)")
    p.add_argument("--codecs", action="store_true", help="also compare lossless frame encodings (speed, size)")
    p.add_argument("--json", action="store_true", help="JSON output (always on; accepted for symmetry)")
    p.set_defaults(func=cmd_bench)


def _parse_part(text: str) -> tuple[int, int]:
    from vgtraj.errors import VgtrajError

    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise VgtrajError(f"--part {text!r}: expected i/n, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise VgtrajError(f"--part {text}: need n >= 1 and 0 <= i < n")
    return i, n


def cmd_rasterize(args) -> int:
    from vgtraj.raster.build import build_dataset
    from vgtraj.raster.config import load_raster_config

    config = load_raster_config(args.config, turn_fraction=args.turn_fraction, turn_balance=args.turn_balance,
                                stride_seconds=args.stride, min_seconds=args.min_seconds)
    command = "vgtraj " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["rasterize"] else None
    manifest = build_dataset(args.inputs, args.out, config, workers=args.workers, max_clips=args.max_clips,
                             part=_parse_part(args.part), clips_per_shard=args.clips_per_shard, seed=args.seed,
                             command=command, progress=not args.no_progress)
    c = manifest["counts"]
    print(json.dumps({"clips": c["clips"], "frames": c["frames"], "shards": len(manifest["shards"]),
                      "turning_fraction": c["turning_fraction"], "natural_turning_fraction": c["natural_turning_fraction"],
                      "turn_balance": manifest["config"]["turn_balance"], "repeats": c["repeats"],
                      "repeats_duplicate": c["repeats_duplicate"], "windows": c["windows"],
                      "windows_dropped": c["windows_dropped"], "skipped_scenes": c["skipped"], "bytes_per_clip": c["bytes_per_clip"], "out": args.out}))
    return 0


def shard_info(specs) -> dict:
    """The `vgtraj info --json` record: reads meta only (frames are not decoded)."""
    from vgtraj.errors import InputError
    from vgtraj.shards.reader import expand_shards, iter_samples, sample_meta

    paths = expand_shards(specs)
    frames, sizes, fps, truth = [], set(), set(), []
    for path in paths:
        for sample in iter_samples(path):
            meta = sample_meta(sample, path)
            frames.append(meta["num_frames"])
            sizes.add((meta["height"], meta["width"]))
            fps.add(float(meta.get("fps", 0)))
            truth.append("truth.npz" in sample)
    if not frames:
        raise InputError(", ".join(paths), "shards hold no clips")
    one = lambda values: sorted(values)[0] if len(values) == 1 else sorted(values)  # noqa: E731
    hw = one(sizes)
    return {
        "clips": len(frames),
        "frames_per_clip": frames[0] if len(set(frames)) == 1 else frames,
        "height": hw[0] if isinstance(hw, tuple) else [s[0] for s in hw],
        "width": hw[1] if isinstance(hw, tuple) else [s[1] for s in hw],
        "fps": one(fps),
        "has_truth": all(truth) if all(truth) or not any(truth) else "partial",
        "shards": len(paths),
    }


def cmd_info(args) -> int:
    info = shard_info(args.shards)
    if args.json:
        print(json.dumps(info))
    else:
        for k, v in info.items():
            print(f"{k:>16}: {v}")
    return 0


def cmd_preview(args) -> int:
    from itertools import islice

    from vgtraj.raster.preview import write_preview
    from vgtraj.shards import iter_clips

    clips = list(islice(iter_clips(args.shards), max(1, args.clips)))
    path = write_preview(clips, args.out, scale=args.scale)
    print(json.dumps({"out": str(path), "clips": len(clips)}))
    return 0


def cmd_bench(args) -> int:
    from vgtraj.raster.bench import bench_raster
    from vgtraj.raster.config import load_raster_config

    print(json.dumps(bench_raster(load_raster_config(args.config), args.scenes, args.runs, args.codecs)))
    return 0
