"""Waymo Open Motion Dataset scenario TFRecords <-> Scenario.

Reading streams one record at a time (constant memory on a 500 MB shard). Writing exists so tests and
users can produce real TFRecords (correct framing and CRCs) from any Scenario, e.g. ScenarioNet scenes.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator

import numpy as np
from google.protobuf.message import DecodeError

from vgtraj.errors import InputError
from vgtraj.scenario import AgentType, LightState, Scenario, ScenarioError
from vgtraj.sources import tfrecord
from vgtraj.sources.womd_schema import LANE_TYPES, ScenarioProto

# Track.object_type -> AgentType (0 unset and 4 other both become OTHER)
AGENT_TYPE = {1: AgentType.VEHICLE, 2: AgentType.PEDESTRIAN, 3: AgentType.CYCLIST}
WOMD_AGENT_TYPE = {AgentType.VEHICLE: 1, AgentType.PEDESTRIAN: 2, AgentType.CYCLIST: 3, AgentType.OTHER: 4}
# TrafficSignalLaneState.state code -> LightState; arrows and flashing collapse onto the plain colour
LIGHT_STATE = np.array([LightState.UNKNOWN, LightState.RED, LightState.YELLOW, LightState.GREEN, LightState.RED,
                        LightState.YELLOW, LightState.GREEN, LightState.RED, LightState.YELLOW], np.int8)
NOT_OBSERVED = -1  # lights_raw code for a frame in which the signal was not reported
LANE_TYPE_CODE = {name: code for code, name in LANE_TYPES.items()}


def light_states(raw: np.ndarray) -> np.ndarray:
    """Map raw WOMD signal codes ([L,T], -1 = not observed) onto LightState codes."""
    raw = np.asarray(raw, np.int16)
    known = (raw >= 0) & (raw < len(LIGHT_STATE))
    return np.where(known, LIGHT_STATE[np.clip(raw, 0, len(LIGHT_STATE) - 1)], LightState.UNKNOWN).astype(np.int8)


def sort_key(light_id: str):
    """Signals are ordered by controlled-lane id (numerically when numeric) in every reader."""
    return (0, int(light_id), "") if light_id.lstrip("-").isdigit() else (1, 0, light_id)


def median_dt(ts, path, record, scenario_id) -> float:
    ts = np.asarray(ts, np.float64).ravel()
    if ts.size < 2 or not np.isfinite(ts).all():
        raise ScenarioError(path, f"need at least 2 finite timestamps to know dt, got {ts.size}", record=record,
                            scenario_id=scenario_id, field="timestamps")
    return round(float(np.median(np.diff(ts))), 6)  # microseconds: drops float noise, keeps real jitter


def scenario_from_proto(msg, path="<memory>", record=None, max_elements: int | None = None) -> Scenario:
    """Map one parsed WOMD ``Scenario`` message onto the contract (validated).

    The arrays are dense [tracks x frames] (and [signals x frames]) however few states the record
    holds, so a small record that lists many empty tracks and many timestamps could ask for gigabytes;
    ``max_elements`` (set from the record's size by :func:`parse_record`) refuses that before allocating.
    """
    sid = msg.scenario_id
    dt = median_dt(msg.timestamps_seconds, path, record, sid)
    t = len(msg.timestamps_seconds)
    n = len(msg.tracks)

    def check(elements: int, what: str) -> None:
        if max_elements is not None and elements > max_elements:
            raise ScenarioError(path, f"{what} need {elements} array elements, more than a record of this size can "
                                f"describe ({max_elements})", record=record, scenario_id=sid, field=what)

    check(6 * n * t, "tracks x timestamps")
    cols = {k: np.zeros((n, t), np.float32) for k in ("x", "y", "heading", "length", "width")}
    valid = np.zeros((n, t), bool)
    for i, track in enumerate(msg.tracks):  # one tuple per state: the attribute reads dominate the cost
        rows = [(s.center_x, s.center_y, s.heading, s.length, s.width, s.valid) for s in track.states[:t]]
        if rows:
            block = np.array(rows, np.float64).T
            k = block.shape[1]
            for name, row in zip(("x", "y", "heading", "length", "width"), block):
                cols[name][i, :k] = row
            valid[i, :k] = block[5] > 0
    lanes, lane_types, lane_ids = [], [], []
    for feature in msg.map_features:
        if feature.WhichOneof("feature_data") != "lane" or not feature.lane.polyline:
            continue
        lanes.append(np.array([(p.x, p.y) for p in feature.lane.polyline], np.float32))
        lane_types.append(LANE_TYPES.get(feature.lane.type, "LANE_UNKNOWN"))
        lane_ids.append(str(feature.id))
    # Signals are keyed by the lane they control (by stop point when no lane is given).
    pos: dict[str, tuple[float, float]] = {}
    raw: dict[str, np.ndarray] = {}
    for frame, dyn in enumerate(msg.dynamic_map_states[:t]):
        for ls in dyn.lane_states:
            key = str(ls.lane) if ls.HasField("lane") else f"stop:{ls.stop_point.x:.2f},{ls.stop_point.y:.2f}"
            if key not in raw:
                check(6 * n * t + 2 * (len(raw) + 1) * t, "signals x timestamps")
                raw[key] = np.full(t, NOT_OBSERVED, np.int16)
                pos[key] = (ls.stop_point.x, ls.stop_point.y)
            raw[key][frame] = ls.state
    light_ids = sorted(raw, key=sort_key)
    lights_raw = np.stack([raw[k] for k in light_ids]) if light_ids else np.zeros((0, t), np.int16)
    has_sdc = msg.HasField("sdc_track_index")
    scenario = Scenario(
        id=sid, source="womd", dt=dt,
        agent_ids=np.array([str(tr.id) for tr in msg.tracks], dtype=str),
        agent_types=np.array([AGENT_TYPE.get(tr.object_type, AgentType.OTHER) for tr in msg.tracks], np.int8),
        valid=valid, ego=msg.sdc_track_index if has_sdc else None,
        lanes=lanes, lane_types=lane_types,
        lights_pos=np.array([pos[k] for k in light_ids], np.float32).reshape(-1, 2),
        lights_state=light_states(lights_raw), lights_raw=lights_raw,
        meta={"file": os.fspath(path), "record": record, "dataset": "womd", "lane_ids": lane_ids,
              "light_ids": light_ids, "current_time_index": msg.current_time_index},
        **cols,
    )
    return scenario.validate(path, record)


def parse_record(payload: bytes, path="<memory>", record=None) -> Scenario:
    try:
        msg = ScenarioProto.FromString(payload)
    except DecodeError as exc:
        raise InputError(path, f"record is not a WOMD Scenario protocol buffer ({exc})", record=record) from None
    return scenario_from_proto(msg, path, record, max_elements=len(payload) + (1 << 20))


def iter_womd(path: str | os.PathLike, skip_bad: bool = False, counts: dict | None = None) -> Iterator[Scenario]:
    """Stream the scenarios of one TFRecord file. With ``skip_bad`` a bad record is skipped and counted
    (a broken length header or a truncation ends the file: the framing cannot be trusted past it)."""
    for index, payload, error in tfrecord.iter_frames(path):
        try:
            if error is not None:
                raise error
            scenario = parse_record(payload, path, index)
        except InputError as exc:
            if not skip_bad:
                raise
            count_skipped(counts, exc)
            continue
        yield scenario


def count_skipped(counts: dict | None, exc: Exception) -> None:
    """Record a skipped bad file or record: ``counts["skipped"]`` += 1, message into ``counts["errors"]``."""
    if counts is not None:
        counts["skipped"] = counts.get("skipped", 0) + 1
        counts.setdefault("errors", []).append(str(exc))


def read_womd(path: str | os.PathLike) -> Iterator[Scenario]:
    """Every scenario of a WOMD scenario TFRecord, streamed; the first bad record raises InputError."""
    return iter_womd(path)


def scenario_to_proto(s: Scenario):
    """A WOMD ``Scenario`` message holding what the contract holds (no velocity, height or z).

    Agent ids that are not int32 numbers (e.g. nuScenes tokens) are replaced by their index; lane and
    signal ids come from ``meta["lane_ids"]``/``meta["light_ids"]`` when numeric, else are numbered.
    """
    msg = ScenarioProto(scenario_id=s.id, sdc_track_index=s.ego,
                        current_time_index=int(s.meta.get("current_time_index", 0) or 0))
    msg.timestamps_seconds.extend((np.arange(s.num_frames) * s.dt).tolist())
    numeric = all(a.lstrip("-").isdigit() and abs(int(a)) < 2**31 for a in s.agent_ids)
    for i in range(s.num_agents):
        track = msg.tracks.add(id=int(s.agent_ids[i]) if numeric else i,
                               object_type=WOMD_AGENT_TYPE[AgentType(int(s.agent_types[i]))])
        rows = zip(*(getattr(s, k)[i].tolist() for k in ("x", "y", "length", "width", "heading")), s.valid[i].tolist())
        for x, y, length, width, heading, ok in rows:
            track.states.add(center_x=x, center_y=y, length=length, width=width, heading=heading, valid=ok)
    lane_ids = s.meta.get("lane_ids") or []
    if not (len(lane_ids) == len(s.lanes) and all(str(v).lstrip("-").isdigit() for v in lane_ids)):
        lane_ids = range(1, len(s.lanes) + 1)
    lane_ids = [int(v) for v in lane_ids]
    for j, (poly, kind) in enumerate(zip(s.lanes, s.lane_types)):
        feature = msg.map_features.add(id=lane_ids[j])
        feature.lane.type = LANE_TYPE_CODE.get(kind, 0)
        for x, y in poly.tolist():
            feature.lane.polyline.add(x=x, y=y)
    light_ids = s.meta.get("light_ids") or []
    if not (len(light_ids) == s.num_lights and all(str(v).lstrip("-").isdigit() for v in light_ids)):
        # ids past every lane id: no false claim to control a drawn lane, and the order is kept
        light_ids = range(max(lane_ids, default=0) + 1, max(lane_ids, default=0) + 1 + s.num_lights)
    light_ids = [int(v) for v in light_ids]
    raw = raw_codes(s)
    for frame in range(s.num_frames):
        dyn = msg.dynamic_map_states.add()
        for k in range(s.num_lights):
            if raw[k, frame] == NOT_OBSERVED:
                continue
            ls = dyn.lane_states.add(lane=light_ids[k], state=int(raw[k, frame]))
            ls.stop_point.x, ls.stop_point.y = (float(v) for v in s.lights_pos[k])
    return msg


def raw_codes(s: Scenario) -> np.ndarray:
    """[L,T] WOMD signal codes: the source's own, else plain ones (RED -> STOP 4, YELLOW 5, GREEN 6)."""
    if s.lights_raw is not None:
        return s.lights_raw
    return np.array([0, 4, 5, 6], np.int16)[np.asarray(s.lights_state, np.int64)]


def write_womd_tfrecord(path: str | os.PathLike, scenarios: Iterable[Scenario]) -> int:
    """Write scenarios as a WOMD scenario TFRecord (atomic); return the number written."""
    return tfrecord.write_records(path, (scenario_to_proto(s).SerializeToString() for s in scenarios))


def synthetic_scenario(seed: int, num_agents: int = 120, num_frames: int = 91, num_lanes: int = 300,
                       num_lights: int = 12, points_per_lane: int = 20) -> Scenario:
    """A random but contract-valid scene of WOMD size, for benchmarks and round-trip tests."""
    rng = np.random.default_rng(seed)
    n, t = num_agents, num_frames
    start = rng.uniform(-100, 100, (n, 2))
    speed = rng.uniform(0, 20, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    steps = np.arange(t) * 0.1
    x = start[:, :1] + np.cos(heading)[:, None] * speed[:, None] * steps
    y = start[:, 1:] + np.sin(heading)[:, None] * speed[:, None] * steps
    valid = rng.random((n, t)) > 0.1
    valid[0] = True
    size = rng.uniform([3.5, 1.6], [5.5, 2.2], (n, 2))
    raw = rng.integers(-1, 9, (num_lights, t)).astype(np.int16)
    return Scenario(
        id=f"{rng.integers(2**63):016x}", source="womd", dt=0.1,
        agent_ids=np.array([str(1000 + i) for i in range(n)]), agent_types=rng.integers(0, 4, n).astype(np.int8),
        x=x, y=y, heading=np.repeat(heading[:, None], t, 1), length=np.repeat(size[:, :1], t, 1),
        width=np.repeat(size[:, 1:], t, 1), valid=valid, ego=0,
        lanes=[np.cumsum(rng.normal(0, 1, (points_per_lane, 2)), 0) for _ in range(num_lanes)],
        lane_types=[LANE_TYPES[int(c)] for c in rng.integers(0, 4, num_lanes)],
        lights_pos=rng.uniform(-50, 50, (num_lights, 2)), lights_state=light_states(raw), lights_raw=raw,
        meta={"light_ids": [str(5000 + k) for k in range(num_lights)]},
    ).validate()
