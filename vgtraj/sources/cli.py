"""`vgtraj inspect` (what is in these scene files) and `vgtraj bench womd` (reader throughput)."""

from __future__ import annotations

import json
import os
import sys

_COLUMNS = (("id", 18), ("source", 20), ("num_frames", 6), ("dt", 7), ("num_agents", 6), ("num_lanes", 6),
            ("num_traffic_lights", 6), ("ego_id", 12))
_HEADERS = {"num_frames": "frames", "num_agents": "agents", "num_lanes": "lanes", "num_traffic_lights": "lights",
            "ego_id": "ego"}


def register(commands, bench) -> None:
    p = commands.add_parser(
        "inspect", help="summarise scenes in WOMD TFRecords / ScenarioNet pickles (files or folders)",
        description="Summarise every scenario in the given files or folders (format detected by content: "
        "WOMD scenario TFRecords or ScenarioNet/SUMO pickles; folders are searched recursively).")
    p.add_argument("paths", nargs="+", metavar="PATH", help="TFRecord, pickle, or folder of either")
    p.add_argument("--json", action="store_true", help="one JSON object per scenario per line")
    p.add_argument("--skip-bad", action="store_true",
                   help="skip bad files/records (reported on stderr) instead of stopping at the first")
    p.set_defaults(func=cmd_inspect)
    b = bench.add_parser("womd", help="WOMD TFRecord reader throughput on a synthetic multi-record file")
    b.add_argument("--records", type=int, default=40, help="records in the synthetic file (default 40)")
    b.add_argument("--agents", type=int, default=150, help="tracks per record (default 150)")
    b.add_argument("--repeats", type=int, default=3, help="timed passes; the median is reported (default 3)")
    b.set_defaults(func=cmd_bench_womd)


def _fmt(key, value) -> str:
    return f"{value:.4g}" if key == "dt" else str(value)


def cmd_inspect(args) -> int:
    from vgtraj.errors import InputError
    from vgtraj.sources import iter_scenarios

    counts: dict = {}
    try:
        for scenario in iter_scenarios(args.paths, skip_bad=args.skip_bad, counts=counts):
            summary = scenario.summary()
            if not args.json and counts["scenarios"] == 1:  # header once something is there to show
                print("  ".join(_HEADERS.get(k, k).ljust(w) for k, w in _COLUMNS))
            if args.json:
                print(json.dumps(summary), flush=True)
            else:
                print("  ".join(_fmt(k, summary[k]).ljust(w) for k, w in _COLUMNS), flush=True)
    except BrokenPipeError:  # `vgtraj inspect ... | head`: the reader has seen enough
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    for message in counts["errors"]:
        print(f"vgtraj inspect: skipped: {message}", file=sys.stderr)
    if counts["skipped"]:
        print(f"vgtraj inspect: {counts['scenarios']} scenarios read, {counts['skipped']} bad files/records "
              "skipped", file=sys.stderr)
    elif counts["scenarios"] == 0:
        raise InputError(" ".join(args.paths), "no WOMD TFRecords or ScenarioNet pickles found")
    return 0


def cmd_bench_womd(args) -> int:
    import statistics
    import tempfile
    import time

    from vgtraj.sources import tfrecord
    from vgtraj.sources.womd import iter_womd, synthetic_scenario, write_womd_tfrecord

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.tfrecord")
        write_womd_tfrecord(path, (synthetic_scenario(i, num_agents=args.agents) for i in range(args.records)))
        size = os.path.getsize(path)

        def timed(fn) -> float:
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                fn()
                times.append(time.perf_counter() - start)
            return statistics.median(times)

        read_s = timed(lambda: sum(1 for _ in iter_womd(path)))
        frame_s = timed(lambda: sum(1 for _ in tfrecord.iter_records(path)))
    import google_crc32c

    mb = size / 1e6
    print(json.dumps({
        "bench": "womd", "records": args.records, "agents_per_record": args.agents, "file_mb": round(mb, 2),
        "crc32c_impl": f"google-crc32c ({google_crc32c.implementation})", "repeats": args.repeats,
        "records_per_s": round(args.records / read_s, 1), "mb_per_s": round(mb / read_s, 1),
        "framing_crc_mb_per_s": round(mb / frame_s, 1),
    }))
    return 0
