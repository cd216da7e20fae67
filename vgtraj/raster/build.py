"""`vgtraj rasterize`: scenes -> WebDataset shards of clips, resumable and splittable across machines.

Two passes. *Plan*: every input scene is read once, cut into windows and turn-balanced (by default
turning windows are repeated, see ``vgtraj.raster.windows``); the chosen clips, in a fixed order, are
saved to ``plan.json`` (reused by a rerun with the same inputs and parameters), so shard ``i`` always
holds the same clips. Shards hold at most ``clips_per_shard`` clips and are cut between scenes where
possible and never between a window and its repeats, so a split by shard (or by the ``split_group`` in
every clip's meta) never puts a repeat on both sides. *Render*: shards are rendered by worker processes
and written atomically (``write_shard``: tmp + rename); a rerun skips finished shards and redoes partial
ones. In one process the scenes read while planning are kept (up to ``SCENE_CACHE_BYTES``) and not read
again. ``part=(i, n)`` takes every n-th input file starting at i, so n
independent jobs (SLURM array, Kubernetes) build one dataset into one folder; the job that finishes
last also writes the combined ``manifest.json`` and ``DATA_CARD.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
import zlib
from pathlib import Path

import numpy as np

from vgtraj.errors import InputError, VgtrajError
from vgtraj.fileio import atomic_write
from vgtraj.raster.config import RasterConfig
from vgtraj.shards.cards import clip_stats, merge_stats, write_card

log = logging.getLogger(__name__)
PLAN_VERSION = 2
SCENE_CACHE_BYTES = 1 << 30  # scenes kept from planning for rendering in the same process


def build_dataset(inputs, out, config: RasterConfig, *, workers: int = 1, max_clips: int | None = None,
                  part: tuple[int, int] = (0, 1), clips_per_shard: int = 64, seed: int = 0,
                  command: str | None = None, progress: bool = True) -> dict:
    """Build (or resume) the dataset in ``out``; returns this part's manifest."""
    from vgtraj.sources.detect import expand_paths

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    index, count = part
    if not (0 <= index < count):
        raise VgtrajError(f"--part {index}/{count}: need 0 <= i < n")
    if clips_per_shard < 1:
        raise VgtrajError("--clips-per-shard must be at least 1")
    files = [str(p) for p, _ in expand_paths(inputs)]
    if not files:
        raise InputError(", ".join(map(str, inputs)), "no scene files found")
    mine = files[index::count]
    tag = "" if count == 1 else f"-p{index:03d}of{count:03d}"
    share = None if max_clips is None else max_clips // count + (1 if index < max_clips % count else 0)
    params = {"config": config.to_dict(), "max_clips": share, "seed": seed, "clips_per_shard": clips_per_shard,
              "files": [[f, os.path.getsize(f)] for f in mine], "version": PLAN_VERSION}
    try:
        plan = _load_or_make_plan(out / f"plan{tag}.json", params, mine, config, share, seed, workers, progress)
        return _render_plan(plan, out, tag, config, mine, part, command, workers, progress, count)
    finally:
        _SCENES.clear()


def _render_plan(plan: dict, out: Path, tag: str, config: RasterConfig, mine: list[str], part: tuple[int, int],
                 command: str | None, workers: int, progress: bool, count: int) -> dict:
    index = part[0]
    entries = plan["clips"]
    if not entries and count > 1:  # an empty slice (fewer files than parts): record it so the others combine
        log.warning("part %d/%d has no clips (%d input files)", index, count, len(mine))
        _write_json(out / f"manifest{tag}.json", _manifest(out, [], out / ".stats", plan, config, mine, part, command))
        _combine_parts(out, count, command)
        return json.loads((out / f"manifest{tag}.json").read_text())
    if not entries:
        c = plan["counts"]
        raise VgtrajError(f"no clips to build: {c['scenarios']} scenes read ({c['skipped']} bad), {c['windows']} windows; "
                          f"lower --min-seconds or check the inputs" + (f" (first error: {c['errors'][0]})"
                                                                         if c["errors"] else ""))
    _report_balance(plan["counts"], entries, config)
    bounds = np.cumsum([0, *plan["shard_sizes"]])
    shards = [entries[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
    names = [f"clips{tag}-{k:06d}.tar" for k in range(len(shards))]
    stats_dir = out / ".stats"
    stats_dir.mkdir(exist_ok=True)
    todo = [k for k, name in enumerate(names) if not (out / name).exists() or not (stats_dir / f"{name}.json").exists()]
    if len(todo) < len(names):
        log.info("resuming: %d of %d shards already complete", len(names) - len(todo), len(names))
    tasks = [(str(out / names[k]), shards[k], plan["files"], config.to_dict()) for k in todo]
    _run(tasks, workers, progress, total=sum(len(shards[k]) for k in todo))
    manifest = _manifest(out, names, stats_dir, plan, config, mine, part, command)
    _write_json(out / f"manifest{tag}.json", manifest)
    if count == 1:
        write_card(out / "DATA_CARD.md", manifest)
    else:
        _combine_parts(out, count, command)
    return manifest


# ---- plan -------------------------------------------------------------------------------------------
def _load_or_make_plan(path: Path, params: dict, files: list[str], config: RasterConfig, max_clips, seed: int,
                       workers: int, progress: bool) -> dict:
    fingerprint = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()
    if path.exists():
        try:
            plan = json.loads(path.read_text())
        except json.JSONDecodeError:
            plan = {}
        if plan.get("fingerprint") == fingerprint:
            return plan
        tag = path.stem[len("plan"):]
        if list(path.parent.glob(f"clips{tag}-*.tar")):  # shards of another plan must not be "resumed"
            raise VgtrajError(f"{path.parent} holds shards built from other inputs or parameters; "
                              "use a new --out folder (or delete its shards and plan*.json)")
    per_file = _map(_plan_file, [(f, config.to_dict(), workers <= 1 or len(files) <= 1) for f in files], workers,
                    progress, "planning", len(files))
    plan = _choose_clips(per_file, config, max_clips, seed, params["clips_per_shard"])
    plan = {"fingerprint": fingerprint, "files": files, **plan}
    _write_json(path, plan)
    return plan


def _choose_clips(per_file: list, config: RasterConfig, max_clips, seed: int, clips_per_shard: int) -> dict:
    """Turn-balance the candidate windows of every scene and lay the chosen clips out in shards."""
    from vgtraj.raster.windows import Window, balance, place_repeats

    scenes, counts = [], {"scenarios": 0, "skipped": 0, "errors": []}
    for fi, (file_scenes, file_counts) in enumerate(per_file):
        counts["scenarios"] += file_counts["scenarios"]
        counts["skipped"] += file_counts["skipped"]
        counts["errors"] += file_counts["errors"][:20]
        scenes += [(fi, *scene) for scene in file_scenes]
    turning = np.array([w["turning"] for *_, windows, _ in scenes for w in windows], bool)
    copies = balance(turning, config.turn_fraction, config.turn_balance, max_clips, seed)
    groups: list[list[list[dict]]] = []  # per scene: [window + its repeats]
    first = 0
    for fi, record, sid, windows, shifted in scenes:
        mine = copies[first:first + len(windows)].tolist()
        first += len(windows)
        repeats = place_repeats([Window(**w) for w in windows], mine, [Window(**w) for w in shifted])
        scene_groups = []
        for w, n, reps in zip(windows, mine, repeats):
            if not n:
                continue
            clip_id = f"{sid}_{w['start']:05d}"
            base = {"file": fi, "record": record, "scenario_id": sid, **w, "clip_id": clip_id, "repeat": 0,
                    "repeat_of": None, "duplicate": False,
                    "seed": zlib.crc32(f"{seed}:{sid}:{w['start']}".encode()) & 0x7FFFFFFF}
            group = [base]
            for k, (rw, duplicate) in enumerate(reps, 1):
                rid = f"{clip_id}_r{k}" if duplicate else f"{sid}_{rw.start:05d}"
                group.append({**base, **dataclasses.asdict(rw), "clip_id": rid, "repeat": k, "repeat_of": clip_id,
                              "duplicate": duplicate,
                              "seed": zlib.crc32(f"{seed}:{sid}:{w['start']}:{k}".encode()) & 0x7FFFFFFF})
            scene_groups.append(group)
        if scene_groups:
            groups.append(scene_groups)
    shards = _pack_shards(groups, clips_per_shard)
    clips = [e for shard in shards for e in shard]
    repeats = [e for e in clips if e["repeat"]]
    counts.update({
        "windows": len(turning),
        "windows_turning": int(turning.sum()),
        "windows_dropped": int((copies == 0).sum()),
        "natural_turning_fraction": round(float(turning.mean()), 4) if len(turning) else None,
        "repeats": len(repeats),
        "repeats_duplicate": sum(e["duplicate"] for e in repeats),
    })
    return {"counts": counts, "clips": clips, "shard_sizes": [len(s) for s in shards]}


def _pack_shards(scenes: list[list[list[dict]]], size: int) -> list[list[dict]]:
    """Consecutive shards of at most ``size`` clips: a scene that fits starts a new shard rather than
    straddling two; a larger scene is cut between windows; a window and its repeats are never cut (a
    group larger than a shard becomes one shard of its own)."""
    shards: list[list[dict]] = [[]]
    for scene in scenes:
        total = sum(len(g) for g in scene)
        if shards[-1] and len(shards[-1]) + total > size and total <= size:
            shards.append([])
        for group in scene:
            if shards[-1] and len(shards[-1]) + len(group) > size:
                shards.append([])
            shards[-1] += group
    return [s for s in shards if s]


def _report_balance(counts: dict, entries: list[dict], config: RasterConfig) -> None:
    target = config.turn_fraction
    achieved = sum(e["turning"] for e in entries) / len(entries)
    natural = counts["windows_turning"], counts["windows"]
    if counts.get("repeats"):
        log.info("turning share %.3f (natural %.3f, %d of %d windows): %d repeats, %d of them duplicates",
                 achieved, counts["natural_turning_fraction"], *natural, counts["repeats"], counts["repeats_duplicate"])
        per_window = counts["repeats"] / max(1, len({e["repeat_of"] for e in entries if e["repeat"]}))
        if per_window > 10:
            log.warning("each repeated window appears %.0f times on average: few distinct turns for a %.2f share",
                        per_window + 1, target)
    if target is not None and target >= 0 and config.turn_balance != "off" and abs(achieved - target) > 0.02:
        log.warning("turning share %.3f, target %.3f (%d turning among %d candidate windows, turn_balance %s)",
                    achieved, target, *natural, config.turn_balance)


def _plan_file(task) -> tuple[list, dict]:
    """Windows of every scene in one input file: [(record, scenario id, [window dicts], [shifted window
    dicts])], counts. ``keep`` (planning in the rendering process) caches the scenes for rendering."""
    from vgtraj.raster.resample import ego_track, resample
    from vgtraj.raster.windows import cut_windows, shifted_windows
    from vgtraj.sources import iter_scenarios

    path, cfg_dict, keep = task
    config = RasterConfig(**cfg_dict)
    counts: dict = {}
    scenes = []
    for record, scenario in enumerate(iter_scenarios([path], skip_bad=True, counts=counts)):
        _, _, heading, valid = ego_track(resample(scenario, config.fps))
        windows = cut_windows(heading, valid, config)
        shifted = shifted_windows(heading, valid, config, windows) if config.turn_balance == "oversample" else []
        scenes.append((record, scenario.id, [dataclasses.asdict(w) for w in windows],
                       [dataclasses.asdict(w) for w in shifted]))
        if keep and windows:
            _keep_scene(path, record, scenario)
    return scenes, counts


class _SceneCache(dict):
    """(path, record) -> Scenario read while planning, popped when rendered; holds at most
    ``SCENE_CACHE_BYTES`` of arrays (the first scenes in plan order, which are rendered first)."""

    held = 0

    def clear(self) -> None:
        super().clear()
        self.held = 0


_SCENES = _SceneCache()


def _keep_scene(path: str, record: int, scenario) -> None:
    size = sum(v.nbytes for v in vars(scenario).values() if isinstance(v, np.ndarray))
    size += sum(lane.nbytes for lane in scenario.lanes)
    if _SCENES.held + size <= SCENE_CACHE_BYTES:
        _SCENES[(path, record)] = scenario
        _SCENES.held += size


# ---- render -----------------------------------------------------------------------------------------
def _run(tasks: list, workers: int, progress: bool, total: int) -> None:
    from tqdm import tqdm

    _cursor.clear()  # in-process runs: never continue an iterator from an earlier build
    with tqdm(total=total, desc="rasterize", unit="clip", disable=not progress or not tasks) as bar:
        for done in _imap(_build_shard, tasks, workers):
            bar.update(done)


def _map(fn, tasks, workers, progress, desc, total):
    from tqdm import tqdm

    return list(tqdm(_imap(fn, tasks, workers), total=total, desc=desc, unit="file", disable=not progress))


def _imap(fn, tasks, workers):
    """In-process for one worker (debuggable, monkeypatchable); otherwise a spawn pool, order kept."""
    if workers <= 1 or len(tasks) <= 1:
        _init_worker()
        yield from map(fn, tasks)
        return
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(min(workers, len(tasks)), initializer=_init_worker) as pool:
        yield from pool.imap(fn, tasks)


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)  # one process = one core; OpenCV's threads only add overhead at 96x54


_cursor: dict = {}


def _scenario(path: str, record: int):
    """The ``record``-th scenario of ``path``; continues the last file's iterator when it can."""
    from vgtraj.sources import iter_scenarios

    if (path, record) in _SCENES:
        return _SCENES.pop((path, record))
    state = _cursor.get("state")
    if state is None or state[0] != path or state[1] > record:
        state = [path, -1, None, iter(iter_scenarios([path], skip_bad=True))]
    while state[1] < record:
        state[2] = next(state[3], None)
        state[1] += 1
        if state[2] is None:
            raise InputError(path, f"has fewer scenarios than when it was planned (record {record}); "
                                   "remove plan*.json to plan again", record=record)
    _cursor["state"] = state
    return state[2]


def _build_shard(task) -> int:
    import cv2

    from vgtraj.raster.render import SceneRenderer
    from vgtraj.shards import write_shard

    shard_path, entries, files, cfg_dict = task
    config = RasterConfig(**cfg_dict)
    stats = []

    def clips():
        renderer, current = None, None
        for e in entries:
            key = (e["file"], e["record"])
            if key != current:
                scenario = _scenario(files[e["file"]], e["record"])
                if scenario.id != e["scenario_id"]:
                    raise InputError(files[e["file"]], f"record {e['record']} is now scenario {scenario.id}, "
                                     f"planned {e['scenario_id']}; remove plan*.json to plan again")
                renderer, current = SceneRenderer(scenario, config), key
            try:
                clip = renderer.render(e["start"], e["num_frames"], e["seed"], turning=e["turning"],
                                       whole_scene=e["whole_scene"], clip_id=e["clip_id"])
            except (ValueError, IndexError, cv2.error) as exc:  # data the renderer cannot draw: name it
                raise InputError(files[e["file"]], f"scenario {e['scenario_id']}, window at frame {e['start']}: "
                                 f"cannot render ({type(exc).__name__}: {exc})", record=e["record"]) from exc
            clip.meta.update({"heading_change_deg": e["heading_change_deg"], "repeat": e["repeat"],
                              "repeat_of": e["repeat_of"], "duplicate": e["duplicate"],
                              "split_group": f"{clip.meta['source']}:{e['scenario_id']}"})
            stats.append(clip_stats(clip))
            yield clip

    write_shard(shard_path, clips())
    stats_path = Path(shard_path).parent / ".stats" / f"{Path(shard_path).name}.json"
    _write_json(stats_path, {"clips": stats})
    return len(entries)


# ---- manifest ---------------------------------------------------------------------------------------
def _manifest(out: Path, names: list[str], stats_dir: Path, plan: dict, config: RasterConfig, files: list[str],
              part: tuple[int, int], command: str | None) -> dict:
    shard_rows, clip_rows = [], []
    for name in names:
        data = (out / name).read_bytes()
        stats = json.loads((stats_dir / f"{name}.json").read_text())["clips"]
        clip_rows += stats
        shard_rows.append({"name": name, "clips": len(stats), "bytes": len(data),
                           "sha256": hashlib.sha256(data).hexdigest()})
    summary = merge_stats(clip_rows)
    total_bytes = sum(s["bytes"] for s in shard_rows)
    summary["bytes_per_clip"] = round(total_bytes / max(1, summary["clips"]), 1)
    return {
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command,
        "part": list(part),
        "inputs": files,
        "config": config.to_dict(),
        "counts": {**{k: v for k, v in plan["counts"].items() if k != "errors"}, **summary},
        "errors": plan["counts"].get("errors", [])[:20],
        "shards": shard_rows,
    }


def _combine_parts(out: Path, count: int, command: str | None) -> None:
    """When every part's manifest is present, write the dataset's manifest.json and DATA_CARD.md."""
    parts = [out / f"manifest-p{i:03d}of{count:03d}.json" for i in range(count)]
    if not all(p.exists() for p in parts):
        missing = sum(not p.exists() for p in parts)
        log.info("%d of %d parts still missing: the last one to finish writes manifest.json", missing, count)
        return
    manifests = [json.loads(p.read_text()) for p in parts]
    clip_rows = [c for m in manifests for s in m["shards"]
                 for c in json.loads((out / ".stats" / f"{s['name']}.json").read_text())["clips"]]
    summary = merge_stats(clip_rows)
    shards = [s for m in manifests for s in m["shards"]]
    summary["bytes_per_clip"] = round(sum(s["bytes"] for s in shards) / max(1, summary["clips"]), 1)
    counts = {k: sum(m["counts"].get(k, 0) or 0 for m in manifests)
              for k in ("scenarios", "skipped", "windows", "windows_turning", "windows_dropped")}
    counts["natural_turning_fraction"] = round(counts["windows_turning"] / max(1, counts["windows"]), 4)
    combined = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command.replace(f"--part {manifests[-1]['part'][0]}/{count}", f"--part $i/{count}")
        if command else None,
        "part": [0, count],
        "inputs": [f for m in manifests for f in m["inputs"]],
        "config": manifests[0]["config"],
        "counts": {**counts, **summary},
        "errors": [e for m in manifests for e in m["errors"]][:20],
        "shards": shards,
    }
    _write_json(out / "manifest.json", combined)
    write_card(out / "DATA_CARD.md", combined)


def _write_json(path: Path, data) -> None:
    atomic_write(path, json.dumps(data, indent=1, sort_keys=True))
