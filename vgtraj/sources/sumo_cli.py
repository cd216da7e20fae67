"""`vgtraj sumo`: simulate SUMO traffic and write ScenarioNet-compatible scene pickles."""

from __future__ import annotations

import argparse
import json
import time


def register(commands, bench) -> None:
    p = commands.add_parser(
        "sumo", help="simulate SUMO traffic into ScenarioNet-compatible scene pickles",
        description="Generate varied road networks (grid, spider, random, perturbed grid) with actuated signals, "
        "random demand with a vehicle mix, simulate them with libsumo at 0.1 s and cut scenes around egos with "
        "enough traffic. Writes sd_sumo_<id>.pkl plus dataset_summary.pkl / dataset_mapping.pkl into --out "
        "(a ScenarioNet database folder). Same seed -> identical scenes. Flags override the --config preset.")
    p.add_argument("--out", required=True, help="output folder (created if missing)")
    p.add_argument("--config", default=None, help="preset name (default, dense, quick) or YAML path (all knobs)")
    p.add_argument("--networks", type=int, default=None, help="networks to generate (preset default 2)")
    p.add_argument("--scenes-per-network", type=int, default=None, help="scenes cut from each network (default 5)")
    p.add_argument("--seconds", type=float, default=None, help="length of each scene in seconds (default 15)")
    p.add_argument("--seed", type=int, default=None, help="master seed (default 0)")
    p.add_argument("--warmup", type=float, default=None, help="seconds simulated before the first scene (default 200)")
    p.add_argument("--workers", type=int, default=None, help="parallel processes, one network each (default: CPUs)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)

    b = bench.add_parser("sumo", help="SUMO scene throughput (JSON: median scenes/s over --repeats runs)",
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    b.add_argument("--config", default=None, help="preset name or YAML path (default: built-in defaults)")
    b.add_argument("--networks", type=int, default=2)
    b.add_argument("--scenes-per-network", type=int, default=5)
    b.add_argument("--seconds", type=float, default=15.0)
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--workers", type=int, default=None)
    b.add_argument("--repeats", type=int, default=3, help="runs; the median is reported")
    b.set_defaults(func=run_bench)


def run(args) -> int:
    from vgtraj.sources.sumo import generate_scenes

    start = time.perf_counter()
    paths = generate_scenes(args.out, networks=args.networks, scenes_per_network=args.scenes_per_network,
                            seconds=args.seconds, seed=args.seed, config=args.config, workers=args.workers,
                            progress=not args.no_progress, warmup=args.warmup)
    elapsed = time.perf_counter() - start
    print(json.dumps({"out": str(args.out), "scenes": len(paths), "seconds": round(elapsed, 2),
                      "scenes_per_s": round(len(paths) / elapsed, 3) if elapsed > 0 else None}))
    return 0 if paths else 1


def run_bench(args) -> int:
    """Wall time and CPU time (of the worker processes and the SUMO tools they run) per repeat."""
    import resource
    import statistics
    import tempfile

    from vgtraj.sources.sumo import generate_scenes

    def cpu() -> float:
        own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    times, cpus, counts = [], [], []
    for _ in range(max(1, args.repeats)):
        with tempfile.TemporaryDirectory(prefix="vgtraj-bench-sumo-") as out:
            start, cpu0 = time.perf_counter(), cpu()
            paths = generate_scenes(out, networks=args.networks, scenes_per_network=args.scenes_per_network,
                                    seconds=args.seconds, seed=args.seed, config=args.config, workers=args.workers,
                                    progress=False)
            times.append(time.perf_counter() - start)
            cpus.append(cpu() - cpu0)
            counts.append(len(paths))
    median = statistics.median(times)
    print(json.dumps({"bench": "sumo", "networks": args.networks, "scenes_per_network": args.scenes_per_network,
                      "seconds": args.seconds, "config": args.config, "repeats": len(times),
                      "scenes": counts[0], "median_s": round(median, 3), "scenes_per_s": round(counts[0] / median, 3),
                      "cpu_s_per_scene": round(statistics.median(cpus) / counts[0], 3),
                      "runs_s": [round(t, 3) for t in times]}))
    return 0
