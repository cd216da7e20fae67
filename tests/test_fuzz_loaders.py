"""Seeded fuzzing of every reader of outside data: damaged scene pickles (the shared real scenes when
VGTRAJ_REAL_DATA is set, and pickles made here by the ScenarioNet writer in protocols 2, 4 and 5),
WOMD TFRecords (raw damage, and damaged payloads framed again with valid CRCs so protobuf parsing is
reached), shard tars (raw damage, and damaged members inside a valid tar), and well-formed scene pickles
holding odd values where the mapping expects arrays, ids and dicts.

Each case runs in a child process (many per child) under a memory cap; it must end in success or in
one InputError naming the file. A signal death, a hang, any other exception or a peak-RSS growth of
more than 500 MB is a failure, reported with the seed so that ``isolated.derive`` rebuilds the file.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
from isolated import run_cases, summary

from vgtraj.shards import Clip, write_shard
from vgtraj.sources import write_womd_tfrecord
from vgtraj.sources.scenarionet import scenario_to_scenarionet_dict
from vgtraj.sources.womd import synthetic_scenario


def _scene(seed: int):
    return synthetic_scenario(seed, num_agents=6, num_frames=12, num_lanes=4, num_lights=2, points_per_lane=5)


def _bases(tmp_path: Path) -> list[tuple[str, str, str, int]]:
    """(reader, base file, mode, cases)."""
    bases = []
    for protocol in (2, 4, 5):
        path = tmp_path / f"sd_synthetic_p{protocol}.pkl"
        d = scenario_to_scenarionet_dict(_scene(protocol))
        d["metadata"]["extra"] = {"scalar": np.float32(1.5), "names": np.array(["a", "bc"]), "flags": np.ones(3, bool)}
        path.write_bytes(pickle.dumps(d, protocol=protocol))
        bases.append(("scenarionet", str(path), "bytes", 60))
    bases.append(("scenarionet", str(tmp_path / "sd_synthetic_p4.pkl"), "object", 80))
    real = os.environ.get("VGTRAJ_REAL_DATA")
    if real and Path(real).is_dir():
        for name in ("waymo_2a1e44d405a6833f.pkl", "nuscenes_scene-1077.pkl"):
            if (Path(real) / name).is_file():
                bases.append(("scenarionet", str(Path(real) / name), "bytes", 40))
    womd = tmp_path / "scenes.tfrecord"
    write_womd_tfrecord(womd, [_scene(s) for s in range(3)])
    bases += [("womd", str(womd), "bytes", 40), ("womd", str(womd), "record", 80)]
    shard = tmp_path / "clips-000000.tar"
    frames = np.zeros((3, 6, 5, 3), np.uint8)
    frames[:, 2] = 200
    truth = {"agent_frame": np.arange(3, dtype=np.int32), "agent_id": np.array(["a", "b", "c"])}
    write_shard(shard, [Clip(key=f"clip{i}", frames=frames, meta={"fps": 10}, truth=truth) for i in range(2)])
    bases += [("shard", str(shard), "bytes", 30), ("shard", str(shard), "member", 60)]
    return bases


def test_damaged_inputs_end_in_success_or_one_named_error(tmp_path):
    cases = []
    for k, (reader, base, mode, count) in enumerate(_bases(tmp_path)):
        suffix = Path(base).suffix
        cases += [{"reader": reader, "base": base, "mode": mode, "seed": 1000 * k + i,
                   "out": str(tmp_path / f"case{k}_{i}{suffix}")} for i in range(count)]
    results = run_cases(cases, timeout_s=60)
    bad = [dict(r, base=c["base"], mode=c["mode"], seed=c["seed"]) for c, r in zip(cases, results)
           if r["outcome"] not in ("ok", "error") or (r["outcome"] == "error" and not r["message"].startswith(c["out"]))
           or r.get("rss_growth_mb", 0) > 500]
    counts = summary(results)
    assert not bad, (counts, bad[:5])
    assert counts.get("error", 0) > len(cases) // 4  # the damage was real: most cases are refused, not ignored
    print(f"{len(cases)} fuzz cases: {counts}")


def test_the_harness_reports_crashes_hangs_and_leaks_per_case():
    cases = [{"reader": "selftest", "path": p} for p in ("ok", "segfault", "ok", "hang", "leak", "ok")]
    results = run_cases(cases, timeout_s=3)
    assert [r["outcome"] for r in results] == ["ok", "crash", "ok", "timeout", "leak", "ok"]
    assert results[1]["message"] == "signal SIGSEGV" and results[4]["type"] == "KeyError"
