"""`vgtraj eval`, `vgtraj sweep` and `vgtraj sweep-trial` (the program a W&B sweep agent calls)."""

from __future__ import annotations

import json
import sys


def register(commands, bench) -> None:
    p = commands.add_parser(
        "eval",
        help="compare generated with real clips: metrics.json, plots, report.html, W&B",
        description="Extract tracks from real and generated clips, compute the paper's nine distributions, "
        "JSD / W1 with real-vs-real floors, safety and object permanence; write metrics.json, "
        "summary.md, PNG/SVG figures and a self-contained report.html under --out.",
    )
    p.add_argument(
        "--real",
        nargs="+",
        required=True,
        metavar="SHARDS",
        help="real shards (files, folders, globs) or a `vgtraj extract` output folder",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--generated", nargs="+", metavar="SHARDS", help="generated shards (or extracted tables)"
    )
    src.add_argument("--ckpt", help="generate --num clips from this checkpoint first (into OUT/generated)")
    p.add_argument("--num", type=int, default=16, help="clips to generate with --ckpt (default 16)")
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="length of each generated clip in seconds (default 15, the paper's clip length)",
    )
    p.add_argument("--seed", type=int, default=0, help="generation seed (default 0)")
    p.add_argument("--decode", choices=("soft", "argmax"), default=None,
                   help="with --ckpt and a layered head: paint the samples soft or in each pixel's most "
                        "likely layer (default: the checkpoint's generator.head_decode)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--config", default=None, help="evaluation config with fixed bins (default conf/eval/default.yaml)"
    )
    p.add_argument("--json", action="store_true", help="print the metrics object as the last line")
    p.add_argument("--compare-to", default=None, metavar="METRICS_JSON",
                   help="another run's metrics.json: report the differences (refused when its evaluation "
                        "config hash or feature version differs)")
    p.add_argument("--allow-config-mismatch", action="store_true",
                   help="with --compare-to: compare even when the evaluation configs differ")
    p.add_argument(
        "--wandb",
        choices=("offline", "online", "disabled"),
        default=None,
        help="W&B mode (default: $WANDB_MODE, else offline; runs go under OUT/wandb)",
    )
    p.add_argument("--group", default=None, help="W&B group (e.g. a sweep name)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_eval)

    s = commands.add_parser(
        "sweep",
        help="run a W&B sweep file locally (grid/random), offline, and compare the trials",
        description="Expand a W&B sweep file (method grid or random) and run its trials one after another "
        "with W&B offline and a shared group; writes sweep_results.csv/.md and sweep.png/.svg. "
        "Where a W&B server is reachable, `wandb sweep FILE` + `wandb agent ID` run the same file.",
    )
    s.add_argument("file", help="sweep YAML (e.g. sweeps/raster_scale.yaml)")
    s.add_argument("--max-trials", type=int, default=None, help="stop after N trials (random: sample N)")
    s.add_argument("--dry-run", action="store_true", help="print the trials and their commands, run nothing")
    s.add_argument("--out", default=None, help="results folder (default runs/sweeps/<sweep name>)")
    s.add_argument("--seed", type=int, default=0, help="seed for random search")
    s.set_defaults(func=_sweep)

    t = commands.add_parser(
        "sweep-trial",
        help="one sweep trial: rasterize at a scale -> train -> generate -> eval",
        description="Called by `wandb agent` or `vgtraj sweep` with --key=value arguments from the sweep file.",
    )
    t.set_defaults(func=_trial, accepts_extra=True)

    r = commands.add_parser(
        "report",
        help="report.html of a training run: scene statistics against the iteration",
        description="Read RUN_DIR/metrics.csv (written by `vgtraj train`) and plot every eval/* scalar the "
        "SceneStatsEval callback logged (mean JSD, per-feature JSD, agents per frame, ego present, lane "
        "share, diversity) against the iteration, with the latest paper figures; writes RUN_DIR/report.html.",
    )
    r.add_argument("run_dir", help="the run's trainer.default_root_dir")
    r.add_argument("--out", default=None, help="output HTML (default RUN_DIR/report.html)")
    r.set_defaults(func=_report)

    b = bench.add_parser(
        "eval", help="scene statistics + divergences (with floors) on synthetic tables (JSON)"
    )
    b.add_argument("--clips", type=int, default=120, help="real clips (generated: 2/3 of that; default 120)")
    b.add_argument("--frames", type=int, default=150, help="frames per clip (default 150 = 15 s at 10 Hz)")
    b.add_argument("--agents", type=int, default=3, help="agents per frame besides ego and one light")
    b.add_argument("--runs", type=int, default=5, help="repetitions; medians are reported")
    b.set_defaults(func=_bench)


def _eval(args) -> int:
    from vgtraj.metrics.evaluate import evaluate, print_summary

    result = evaluate(
        args.real,
        args.out,
        generated=args.generated,
        ckpt=args.ckpt,
        num=args.num,
        seconds=args.seconds,
        seed=args.seed,
        decode=args.decode,
        config_path=args.config,
        wandb_mode=args.wandb,
        progress=not args.no_progress and sys.stderr.isatty(),
        wandb_group=args.group,
        compare_to=args.compare_to,
        allow_mismatch=args.allow_config_mismatch,
    )
    print_summary(result, args.config)
    print(f"report: {args.out}/report.html")
    if args.json:
        print(json.dumps(result, default=str))
    return 0


def _report(args) -> int:
    from vgtraj.report.html import write_training_report

    print(f"report: {write_training_report(args.run_dir, args.out)}")
    return 0


def _bench(args) -> int:
    from vgtraj.metrics.evaluate import bench_eval

    print(json.dumps(bench_eval(args.clips, args.frames, args.agents, args.runs)))
    return 0


def _sweep(args) -> int:
    from vgtraj.metrics.sweep import run_sweep

    run_sweep(args.file, out=args.out, max_trials=args.max_trials, dry_run=args.dry_run, seed=args.seed)
    return 0


def _trial(args) -> int:
    from vgtraj.metrics.sweep import parse_trial_args, run_trial

    run_trial(parse_trial_args(getattr(args, "extra", [])))
    return 0
