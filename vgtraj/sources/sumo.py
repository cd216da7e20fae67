"""SUMO as the embedded scene source: simulated traffic written as ScenarioNet-compatible pickles.

Each network runs in its own spawned process (one libsumo per process: a second ``start`` in the same
process silently replaces the first). A network is generated, filled with seeded random demand, warmed
up, then recorded in windows of ``seconds``; each window yields scenes around different egos that have
enough traffic nearby. SUMO reports the front-bumper centre and a compass angle (0 = north, clockwise):
box centre = front - L/2 (sin a, cos a), math heading = radians(90 - a). Everything is seeded, so the
same seed gives byte-identical pickles.
"""

from __future__ import annotations

import logging
import os
import pickle
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from vgtraj.errors import InputError, VgtrajError
from vgtraj.fileio import atomic_path
from vgtraj.presets import preset_file
from vgtraj.sources.sumo_scene import Window, pick_egos, scene_dict, summary_entry

log = logging.getLogger(__name__)

SUMMARY_FILE = "dataset_summary.pkl"
MAPPING_FILE = "dataset_mapping.pkl"


def _mix():
    # [mean, sd, min, max] in metres; vclass is SUMO's vehicle class
    return {
        "passenger": {"share": 0.62, "length": [4.5, 0.35, 3.6, 5.3], "width": [1.8, 0.08, 1.6, 2.0],
                      "height": [1.5, 0.1, 1.3, 1.8]},
        "van": {"share": 0.12, "vclass": "delivery", "length": [5.6, 0.5, 4.8, 6.9],
                "width": [2.0, 0.07, 1.85, 2.2], "height": [2.3, 0.2, 1.9, 2.8]},
        "truck": {"share": 0.09, "length": [9.0, 2.5, 6.0, 16.5], "width": [2.45, 0.05, 2.3, 2.55],
                  "height": [3.4, 0.3, 2.8, 4.0]},
        "bus": {"share": 0.06, "length": [12.0, 0.8, 10.5, 13.5], "width": [2.55, 0.03, 2.5, 2.6],
                "height": [3.1, 0.1, 2.9, 3.3]},
        "motorcycle": {"share": 0.06, "length": [2.1, 0.15, 1.8, 2.5], "width": [0.8, 0.06, 0.7, 0.95],
                       "height": [1.4, 0.1, 1.2, 1.6]},
        "bicycle": {"share": 0.05, "length": [1.7, 0.1, 1.5, 1.9], "width": [0.6, 0.05, 0.5, 0.7],
                    "height": [1.7, 0.1, 1.5, 1.9]},
    }


@dataclass
class SumoConfig:
    """Every knob of SUMO scene generation; conf/sumo/*.yaml presets override these, CLI flags override those."""

    networks: int = 2
    scenes_per_network: int = 5
    seconds: float = 15.0  # length of one scene
    seed: int = 0
    step_length: float = 0.1  # s; also the scene's dt
    warmup: float = 200.0  # s simulated before the first window, so the network is full
    net_kinds: list = field(default_factory=lambda: ["grid", "spider", "random", "perturbed_grid"])
    net: dict = field(default_factory=lambda: {
        "grid_number": [3, 5], "grid_length": [100.0, 200.0],
        "spider_arms": [3, 6], "spider_circles": [2, 4], "spider_radius": [80.0, 150.0],
        "rand_iterations": [25, 50], "rand_min_distance": [80.0, 120.0], "rand_max_distance": [150.0, 250.0],
        "perturb": [8.0, 20.0],  # sd (m) of the perturbed grid's node offsets
        "max_lanes": 3, "speed": 13.89, "tls_threshold": 40, "tls_type": "actuated",
    })
    demand: dict = field(default_factory=lambda: {
        "period": [0.7, 1.2], "fringe_factor": 5, "min_trip_distance": 100.0, "num_vtypes": 40, "mix": _mix(),
    })
    ego_classes: list = field(default_factory=lambda: ["passenger", "delivery"])
    ego_radius: float = 50.0  # m; neighbours counted within this radius of the ego (middle frame)
    min_neighbors: int = 4  # an ego needs at least this many other agents within ego_radius
    ego_min_travel: float = 5.0  # m the ego must move during its scene
    egos_per_window: int = 2  # scenes cut around different egos from one recorded window
    max_record_factor: float = 3.0  # give up on a network after recording factor * scenes * seconds
    agent_radius: float = 100.0  # m; agents that come this close to the ego are kept
    map_radius: float = 150.0  # m; lanes and signals this close to the ego's path are kept
    lane_spacing: float = 1.0  # m between resampled lane centre-line points
    time_to_teleport: float = 120.0  # s a jammed vehicle waits before SUMO teleports it (marked invalid)
    lanechange_duration: float = 2.0  # s a lane change takes (SUMO's default 0 jumps a lane in one step)
    warmup_step: float = 1.0  # s; the warm-up runs at this coarser step (set to step_length to disable)
    settle: float = 5.0  # s simulated at step_length after the warm-up, before the first window
    max_yaw_rate: float = 120.0  # deg/s; a faster heading swing (SUMO chord artefact) ends the track

    def validate(self, where: str = "config") -> SumoConfig:
        for f in fields(self):  # YAML and CLI values arrive as whatever was typed: coerce the scalars
            kind = type(getattr(SumoConfig, f.name, None))
            if kind in (int, float):
                try:
                    setattr(self, f.name, kind(getattr(self, f.name)))
                except (TypeError, ValueError):
                    raise VgtrajError(f"{where}: {f.name} must be a number, got {getattr(self, f.name)!r}") from None
        if self.networks < 1 or self.scenes_per_network < 1 or self.seed < 0:
            raise VgtrajError(f"{where}: networks and scenes_per_network must be >= 1, seed >= 0")
        if not (self.seconds > 0 and self.step_length > 0 and self.warmup >= 0):
            raise VgtrajError(f"{where}: seconds and step_length must be > 0, warmup >= 0")
        coarse = self.warmup / self.warmup_step
        if self.warmup_step > self.step_length and abs(coarse - round(coarse)) > 1e-6:
            raise VgtrajError(f"{where}: warmup {self.warmup} s must be a multiple of warmup_step {self.warmup_step} s")
        from vgtraj.sources.sumo_net import NET_KINDS

        bad = [k for k in self.net_kinds if k not in NET_KINDS]
        if bad or not self.net_kinds:
            raise VgtrajError(f"{where}: net_kinds {bad or '[]'} not in {list(NET_KINDS)}")
        return self


def _merge(base: dict, over: dict, where: str, prefix: str = "") -> dict:
    """Deep-merge ``over`` into ``base``; unknown keys are an error (typos must not pass silently)."""
    out = dict(base)
    for key, value in over.items():
        if key not in base and prefix != "demand.mix.":
            raise VgtrajError(f"{where}: unknown key {prefix}{key!r}; known: {', '.join(sorted(base))}")
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = _merge(base[key], value, where, f"{prefix}{key}.")
        else:
            out[key] = value
    return out


def load_config(path=None, **overrides) -> SumoConfig:
    """Defaults, then the preset ``path`` (a shipped name such as ``quick``, or a YAML path), then
    non-None ``overrides`` (CLI flags)."""
    values = asdict(SumoConfig())
    if path is not None:
        import yaml

        path = preset_file("sumo", path)
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise InputError(path, f"cannot read SUMO preset: {exc}") from None
        if not isinstance(data, dict):
            raise InputError(path, "a SUMO preset must be a mapping of knob: value")
        values = _merge(values, data, str(path))
    values = _merge(values, {k: v for k, v in overrides.items() if v is not None}, "settings")
    return SumoConfig(**{f.name: values[f.name] for f in fields(SumoConfig)}).validate(str(path or "config"))


# ---------------------------------------------------------------- simulation (runs in a worker process)


def _record_window(ls, frames: int, static: dict, tls_ids: list, teleporting: set, cfg: SumoConfig) -> Window:
    """Step ``frames`` times, collecting subscribed vehicle states; teleported vehicles become invalid.

    ``teleporting`` (vehicles off the network between a teleport's start and end) persists across windows.
    """
    from libsumo import constants as tc

    start = ls.simulation.getTime()
    rows: dict[str, np.ndarray] = {}
    gone: set[str] = set()
    signals = {tl: [] for tl in tls_ids}
    for f in range(frames):
        ls.simulation.step()
        for vid in ls.simulation.getDepartedIDList():
            _subscribe(ls, vid, static)
        started = ls.simulation.getStartingTeleportIDList()
        teleporting.update(started)
        teleporting.difference_update(ls.simulation.getEndingTeleportIDList())
        gone.update(started)
        gone.update(ls.simulation.getCollidingVehiclesIDList())
        for vid, res in ls.vehicle.getAllSubscriptionResults().items():
            if vid in gone or vid in teleporting:
                continue
            px, py = res[tc.VAR_POSITION]
            if abs(px) > 1e7 or abs(py) > 1e7:  # SUMO's INVALID_DOUBLE_VALUE while off the network
                continue
            row = rows.get(vid)
            if row is None:
                row = rows[vid] = np.zeros((frames, 5), np.float64)
            row[f] = (px, py, res[tc.VAR_ANGLE], res[tc.VAR_SPEED], 1.0)
        for tl in tls_ids:
            signals[tl].append(ls.trafficlight.getRedYellowGreenState(tl))
    ids = sorted(rows, key=lambda v: (len(v), v))
    arr = np.stack([rows[v] for v in ids]) if ids else np.zeros((0, frames, 5))
    lengths = np.array([static[v][1] for v in ids], np.float64)[:, None]
    angle = np.radians(arr[..., 2])
    x = arr[..., 0] - lengths / 2 * np.sin(angle)
    y = arr[..., 1] - lengths / 2 * np.cos(angle)
    heading = np.radians(90.0 - arr[..., 2])
    heading = (heading + np.pi) % (2 * np.pi) - np.pi
    valid = arr[..., 4] > 0
    # SUMO's angle is the front-back chord; on sharp junction lanes it can swing faster than any vehicle
    # turns: drop the rest of such a track (like a teleport) instead of keeping a box that jumps.
    turn = np.abs((np.diff(heading, axis=1) + np.pi) % (2 * np.pi) - np.pi)
    jump = valid[:, 1:] & valid[:, :-1] & (turn > np.radians(cfg.max_yaw_rate) * cfg.step_length)
    after = np.concatenate([np.zeros((len(ids), 1), bool), np.cumsum(jump, axis=1) > 0], axis=1)
    valid &= ~after
    cut = {v: "teleport" for v in ids if v in gone}
    cut.update({ids[i]: "yaw_jump" for i in np.flatnonzero(jump.any(axis=1))})
    return Window(start=start, ids=ids, static=[static[v] for v in ids], x=x, y=y, heading=heading,
                  speed=arr[..., 3], valid=valid, signals=signals, cut=cut)


def _subscribe(ls, vid: str, static: dict) -> None:
    from libsumo import constants as tc

    ls.vehicle.subscribe(vid, [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED])
    static[vid] = (ls.vehicle.getVehicleClass(vid), ls.vehicle.getLength(vid), ls.vehicle.getWidth(vid),
                   ls.vehicle.getHeight(vid))


def _write_pickle(path: Path, obj) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        pickle.dump(obj, fh, protocol=4)


def simulate_network(cfg: SumoConfig, index: int, out_dir: Path, progress=None) -> list[tuple[str, dict]]:
    """Generate, simulate and cut one network; returns (file name, metadata) of each scene written.

    Call it in a fresh process (libsumo holds one simulation per process); ``progress()`` is called
    after each scene.
    """
    import libsumo as ls

    from vgtraj.sources import sumo_net

    rng = np.random.default_rng([cfg.seed, index])
    kind = cfg.net_kinds[int(rng.integers(len(cfg.net_kinds)))]
    net_seed, demand_seed, sim_seed = (int(s) for s in rng.integers(1, 2**31 - 1, size=3))
    frames = int(round(cfg.seconds / cfg.step_length))
    budget = cfg.max_record_factor * cfg.scenes_per_network * cfg.seconds
    written: list[tuple[str, dict]] = []
    with tempfile.TemporaryDirectory(prefix="vgtraj-sumo-") as tmp:
        tmp = Path(tmp)
        net_path, net_params = sumo_net.build_network(kind, rng, cfg, tmp, net_seed)
        routes, dem_params = sumo_net.build_demand(net_path, rng, cfg, tmp, demand_seed, cfg.warmup + budget)
        smap = sumo_net.read_map(net_path, cfg.lane_spacing)
        common = [sumo_net.sumo_binary("sumo"), "-n", str(net_path), "-r", str(routes), "--seed", str(sim_seed),
                  "--time-to-teleport", str(cfg.time_to_teleport), "--lanechange.duration",
                  str(cfg.lanechange_duration), "--no-step-log", "--no-warnings", "--xml-validation", "never",
                  "--ignore-route-errors"]
        begin = _warm_up(common, cfg, tmp)
        ls.start([*common, "--step-length", str(cfg.step_length), *begin])
        try:
            info = {"version": f"SUMO {ls.getVersion()[1].split()[-1]}",
                    "source_file": f"sumo:seed={cfg.seed}:network={index}",
                    "extra": {"seed": cfg.seed, "network_index": index, "network_kind": kind,
                              "network_params": net_params, "demand_params": dem_params,
                              "warmup": float(cfg.warmup), "warmup_step": float(cfg.warmup_step)}}
            tls_ids = sorted({light.tls for light in smap.lights})
            static: dict = {}
            ls.simulation.step(cfg.warmup + cfg.settle)
            for vid in ls.vehicle.getIDList():
                _subscribe(ls, vid, static)
            used: set[str] = set()
            teleporting: set[str] = set()
            while len(written) < cfg.scenes_per_network and ls.simulation.getTime() - cfg.warmup < budget:
                if ls.simulation.getMinExpectedNumber() == 0:
                    break
                win = _record_window(ls, frames, static, tls_ids, teleporting, cfg)
                for ego in pick_egos(win, cfg, used, rng):
                    if len(written) >= cfg.scenes_per_network:
                        break
                    used.add(win.ids[ego])
                    scene_id = f"{cfg.seed}-{index:03d}-{len(written):03d}"
                    scene = scene_dict(win, ego, smap, cfg, scene_id, info)
                    name = f"sd_sumo_{scene_id}.pkl"
                    _write_pickle(out_dir / name, scene)
                    written.append((name, summary_entry(scene["metadata"])))
                    if progress is not None:
                        progress()
        finally:
            ls.close()
    if len(written) < cfg.scenes_per_network:
        log.warning("network %d (%s): only %d of %d scenes found egos with >= %d neighbours",
                    index, kind, len(written), cfg.scenes_per_network, cfg.min_neighbors)
    return written


def _warm_up(common: list, cfg: SumoConfig, tmp: Path) -> list[str]:
    """Fill the network with the sumo binary at the coarse ``warmup_step`` (10x fewer steps than 0.1 s)
    and hand over through a saved state; returns the extra arguments that load it."""
    from vgtraj.sources.sumo_net import run_tool

    step = cfg.warmup_step
    if cfg.warmup <= 0 or step <= cfg.step_length:
        return []
    state = tmp / "warmup.state.xml"
    run_tool([*common, "--step-length", str(step), "--begin", "0", "--end", str(cfg.warmup + step),
              "--save-state.times", str(cfg.warmup), "--save-state.files", str(state)], "sumo warm-up")
    if not state.exists():
        raise VgtrajError(f"sumo warm-up wrote no state at t={cfg.warmup}: warmup must be a multiple of warmup_step")
    return ["--load-state", str(state)]


# ---------------------------------------------------------------- driver (parent process)


def _worker(cfg: SumoConfig, index: int, out_dir: str, queue) -> None:
    """One network in a fresh process; reports ("scene" | "done" | "error", index, value) on ``queue``."""
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    try:
        entries = simulate_network(cfg, index, Path(out_dir), lambda: queue.put(("scene", index, None)))
        queue.put(("done", index, entries))
    except Exception as exc:  # custom exceptions do not all survive pickling: send the message
        queue.put(("error", index, str(exc) if isinstance(exc, VgtrajError) else f"{type(exc).__name__}: {exc}"))


def _run_networks(cfg: SumoConfig, out: Path, workers: int, bar) -> dict[int, list]:
    """Run every network in its own spawned process, ``workers`` at a time; a crashed one is an error."""
    import multiprocessing as mp
    import queue as queues

    ctx = mp.get_context("spawn")
    messages = ctx.Queue()
    todo, running, results = list(range(cfg.networks)), {}, {}
    try:
        while todo or running:
            while todo and len(running) < workers:
                i = todo.pop(0)
                running[i] = ctx.Process(target=_worker, args=(cfg, i, str(out), messages), daemon=True)
                running[i].start()
            try:
                kind, i, value = messages.get(timeout=0.5)
            except queues.Empty:
                for i, proc in running.items():
                    if proc.exitcode not in (None, 0):  # died without a word (a crash in SUMO)
                        raise VgtrajError(f"SUMO network {i} (seed {cfg.seed}): worker died with exit code "
                                          f"{proc.exitcode} (a script that calls generate_scenes needs an "
                                          "`if __name__ == '__main__':` guard; workers are spawned)") from None
                continue
            if kind == "scene":
                bar.update(1)
            elif kind == "error":
                raise VgtrajError(f"SUMO network {i} (seed {cfg.seed}): {value}")
            else:
                results[i] = value
                running.pop(i).join()
    finally:
        for proc in running.values():
            proc.terminate()
    return results


def generate_scenes(out_dir, networks: int = 1, scenes_per_network: int = 2, seconds: float = 15.0, seed: int = 0,
                    config=None, workers: int | None = None, progress: bool = True, **overrides) -> list[Path]:
    """Simulate ``networks`` networks in parallel processes; write ``scenes_per_network`` scenes each.

    ``config`` is a SumoConfig, a preset YAML path, or None (defaults); the explicit arguments and
    ``overrides`` (any SumoConfig field) win over it. Returns the scene pickles written, in order;
    ``dataset_summary.pkl`` and ``dataset_mapping.pkl`` make ``out_dir`` a ScenarioNet database.
    """
    from tqdm import tqdm

    explicit = {"networks": networks, "scenes_per_network": scenes_per_network, "seconds": seconds,
                "seed": seed, **overrides}
    if isinstance(config, SumoConfig):
        cfg = SumoConfig(**{**asdict(config), **{k: v for k, v in explicit.items() if v is not None}}).validate()
    else:
        cfg = load_config(config, **explicit)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workers = max(1, min(workers or os.cpu_count() or 1, cfg.networks))
    total = cfg.networks * cfg.scenes_per_network
    with tqdm(total=total, desc="sumo scenes", unit="scene", disable=not progress) as bar:
        results = _run_networks(cfg, out, workers, bar)
    entries = [e for i in sorted(results) for e in results[i]]
    if not entries:
        raise VgtrajError(f"no SUMO scene found an ego with >= {cfg.min_neighbors} neighbours within "
                          f"{cfg.ego_radius} m: raise demand (smaller demand.period) or lower min_neighbors")
    _write_index(out, entries)
    return [out / name for name, _ in entries]


def _write_index(out: Path, entries: list[tuple[str, dict]]) -> None:
    """dataset_summary.pkl (file -> metadata) and dataset_mapping.pkl (file -> sub-folder, "" here).

    Entries of earlier runs into the same folder are kept when their pickles still exist.
    """
    summary = {}
    old = out / SUMMARY_FILE
    if old.exists():
        try:
            from vgtraj.sources.scenarionet import load_pickle  # the restricted unpickler

            previous = load_pickle(old)
            summary = {k: v for k, v in previous.items() if (out / k).exists()} if isinstance(previous, dict) else {}
        except Exception:  # an unreadable or foreign index is rebuilt from this run only
            summary = {}
    summary.update(dict(entries))
    summary = dict(sorted(summary.items()))
    _write_pickle(old, summary)
    _write_pickle(out / MAPPING_FILE, {k: "" for k in summary})
