"""Scene statistics from extracted tracks: the paper's nine distributions, safety and object permanence.

Input are the extraction tables (``vgtraj.extract``): ``tracks`` (one row per detected object per frame,
ego frame, metres) and ``lights`` (one row per light per frame). Every sample keeps the clip it came from,
so divergences can split and bootstrap by clip (``vgtraj.metrics.divergence``).

Definitions (stated once here, used everywhere; ``FEATURE_VERSION`` changes when one does):

- Frames: every frame of every clip counts, frames without any detection included; a clip's frame
  count comes from its meta (shards) or its tables (``vgtraj.extract.tables`` stores it), never from
  the last row seen.
- Objects: *road users* are the ego and the ``agent`` rows; *identified objects* are road users and
  lights (the paper's word). Every detection is used, border-touching ones included: the round trip
  scores boxes down to 25 % visible (and reports the rest) against their visible part, which is what
  a detected centre is.
- ``sizes``: box area (m²) of every non-ego identified object not touching the border (a cut box's
  area is not its size); the ego is one constant size. Bimodal: lights ≈ 4 m², road users ≈ 12–14 m².
- ``density``: identified objects per frame (ego and lights included, so an empty road is 1).
- ``unknown_per_frame``: ``unknown`` detections per frame.
- ``min_center_distance`` / ``min_edge_distance``: smallest centre-to-centre distance / gap between
  the box polygons (0 when they overlap) over pairs of road users, one sample per frame with at least
  two road users (the same frames for both).
- ``rel_speed`` / ``rel_accel``: the paper's signed relative motion: velocity / acceleration of each
  agent detection relative to the ego, along the ego heading (``rel_vx`` / ``rel_ax``): positive for
  road users overtaking the ego, negative for oncoming ones and those the ego overtakes. One sample
  per agent detection with an estimate. Extra (not among the nine): ``rel_speed_magnitude`` (|v_rel|)
  and ``rel_accel_magnitude`` (d|v_rel|/dt).
- ``ego_speed_green`` / ``ego_speed_red``: ego speed (m/s) in frames where a light of that state is within
  ``near_light_m`` of the ego centre (one sample per frame).
- safety: ``collision_rate`` = fraction of frames where two road-user boxes overlap; a red-light violation
  = a road user whose along-heading offset to a red light's stop point changes sign between two frames
  while the light's lateral offset is within ``lane_half_width_m`` (either direction, since detected boxes
  do not tell front from back).
- permanence: tracks (agents, lights) born after the first frame or dying before the last one without
  touching the border; a birth next to an existing object (within ``split_gate_m`` at the previous frame)
  is a split, a death next to an object that goes on is a merge, the rest are hallucinations / vanishings.
  ``long_track_share``: the share of tracked agent and light detections whose track spans at least
  ``LONG_TRACK_FRAMES`` frames (2 s at the rasters' 10 fps); a blob the detector sees on and off is
  counted every frame it is seen, so counts per frame can match real while this share does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vgtraj.errors import InputError

FEATURES = (
    "sizes",
    "min_center_distance",
    "density",
    "unknown_per_frame",
    "rel_speed",
    "rel_accel",
    "min_edge_distance",
    "ego_speed_green",
    "ego_speed_red",
)
EXTRA_FEATURES = ("rel_speed_magnitude", "rel_accel_magnitude")  # reported, not in the mean
FEATURE_VERSION = 2  # 1: magnitudes as rel_speed/rel_accel, density without lights, centre distance at > 2
CATEGORIES = ("ego", "agent", "light", "unknown")  # integer category codes index this tuple
RED, GREEN = 1, 3
LONG_TRACK_FRAMES = 20


@dataclass
class StatsParams:
    near_light_m: float = 10.0
    lane_half_width_m: float = 2.0
    split_gate_m: float = 2.0

    @classmethod
    def from_config(cls, config: dict) -> StatsParams:
        stats = (config or {}).get("stats", {})
        return cls(**{k: float(v) for k, v in stats.items() if k in cls.__dataclass_fields__})


@dataclass
class SceneStats:
    """Per-feature samples with the clip of each sample, plus scalar safety/permanence summaries."""

    samples: dict[str, np.ndarray]
    sample_clips: dict[str, np.ndarray]  # same lengths as samples: clip key of each value
    clips: np.ndarray  # every clip key, including clips that gave no sample
    safety: dict = field(default_factory=dict)
    permanence: dict = field(default_factory=dict)
    num_frames: int = 0
    # split group of each clip (aligned with ``clips``: a window and its turn repeats share one, from the
    # clip meta's ``split_group``); None: every clip is its own group. Real-vs-real floors split by group.
    clip_groups: np.ndarray | None = None

    def subset(self, keep: np.ndarray) -> SceneStats:
        """The samples of the clips in ``keep`` (scalars are not recomputed)."""
        keep = np.asarray(keep)
        masks = {f: np.isin(self.sample_clips[f], keep) for f in self.samples}
        return SceneStats(
            samples={f: v[masks[f]] for f, v in self.samples.items()},
            sample_clips={f: c[masks[f]] for f, c in self.sample_clips.items()},
            clips=self.clips[np.isin(self.clips, keep)],
            clip_groups=None if self.clip_groups is None else self.clip_groups[np.isin(self.clips, keep)],
        )


def as_columns(table) -> dict[str, np.ndarray]:
    """dict of columns, pyarrow Table or pandas DataFrame -> dict of numpy columns."""
    if table is None:
        return {}
    if hasattr(table, "column_names"):  # pyarrow
        return {n: table.column(n).to_numpy(zero_copy_only=False) for n in table.column_names}
    if hasattr(table, "columns") and hasattr(table, "to_numpy"):  # pandas
        return {str(n): table[n].to_numpy() for n in table.columns}
    return {k: np.asarray(v) for k, v in table.items()}


def _categories(col: np.ndarray) -> np.ndarray:
    col = np.asarray(col)
    if col.dtype.kind in "iu":
        return np.asarray(CATEGORIES, dtype=object)[col]
    return np.char.lower(col.astype(str))


def _nrows(cols: dict) -> int:
    return len(next(iter(cols.values()))) if cols else 0


def _take(cols: dict, mask: np.ndarray) -> dict:
    return {k: v[mask] for k, v in cols.items()}


def _frame_counts(tracks: dict, lights: dict, num_frames: dict | None) -> dict[str, int]:
    """Frames per clip: ``num_frames`` (clip meta or the tables' stored counts) for every clip it names;
    only a clip it does not name (in-memory tables without counts) is sized by its last row. A row
    beyond its clip's stated length is an error, not a longer clip."""
    counts = {str(k): int(v) for k, v in (num_frames or {}).items()}
    stated = set(counts)
    for cols in (tracks, lights):
        if not cols:
            continue
        for clip, frame in zip(cols["clip"].astype(str), cols["frame"]):
            if clip in stated:
                if int(frame) >= counts[clip]:
                    raise InputError(clip, f"row at frame {int(frame)} but the clip has {counts[clip]} frames")
            else:
                counts[clip] = max(counts.get(clip, 0), int(frame) + 1)
    return counts


def box_corners(x, y, heading, length, width) -> np.ndarray:
    """[N,4,2] corners of rotated boxes, counter-clockwise."""
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = length / 2, width / 2
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], np.float64)  # (along, across) signs
    dx = local[None, :, 0] * hl[:, None]
    dy = local[None, :, 1] * hw[:, None]
    return np.stack(
        [x[:, None] + c[:, None] * dx - s[:, None] * dy, y[:, None] + s[:, None] * dx + c[:, None] * dy], -1
    )


def box_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Edge-to-edge distance between paired convex quads a, b [P,4,2]; 0 where they overlap."""

    def separated(p, q):  # a separating axis among p's edge normals?
        edges = np.roll(p, -1, axis=1) - p
        normals = np.stack([-edges[..., 1], edges[..., 0]], -1)  # [P,4,2]
        proj_p = np.einsum("pkd,pjd->pkj", normals, p)
        proj_q = np.einsum("pkd,pjd->pkj", normals, q)
        return np.any((proj_p.max(-1) < proj_q.min(-1)) | (proj_q.max(-1) < proj_p.min(-1)), axis=1)

    def point_to_edges(p, q):  # min distance of p's corners to q's edges
        start, end = q, np.roll(q, -1, axis=1)
        seg = (end - start)[:, None]  # [P,1,4,2]
        rel = p[:, :, None] - start[:, None]  # [P,4,4,2]
        t = np.clip((rel * seg).sum(-1) / np.maximum((seg * seg).sum(-1), 1e-12), 0, 1)
        return np.linalg.norm(rel - t[..., None] * seg, axis=-1).min(axis=(1, 2))

    apart = separated(a, b) | separated(b, a)
    gap = np.minimum(point_to_edges(a, b), point_to_edges(b, a))
    return np.where(apart, gap, 0.0)


def _same_frame_pairs(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i < j, of rows sharing ``key``; rows must be sorted by key."""
    left, right = [], []
    n = len(key)
    k = 1
    while k < n:
        same = key[:-k] == key[k:]
        if not same.any():
            break
        idx = np.nonzero(same)[0]
        left.append(idx)
        right.append(idx + k)
        k += 1
    if not left:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(left), np.concatenate(right)


def _per_frame_min(frame_key, values, num_keys) -> np.ndarray:
    out = np.full(num_keys, np.inf)
    np.minimum.at(out, frame_key, values)
    return out


def compute_stats(
    tracks, lights=None, num_frames: dict | None = None, params: StatsParams | None = None
) -> SceneStats:
    """All distributions and summaries for one set of clips (see the module docstring)."""
    params = params or StatsParams()
    tracks, lights = as_columns(tracks), as_columns(lights)
    counts = _frame_counts(tracks, lights, num_frames)
    clip_keys = np.array(sorted(counts), dtype=object)
    clip_code = {k: i for i, k in enumerate(clip_keys)}
    offsets = np.concatenate([[0], np.cumsum([counts[k] for k in clip_keys])]).astype(np.int64)
    total_frames = int(offsets[-1])
    frame_clip = np.repeat(np.arange(len(clip_keys)), np.diff(offsets))  # clip code of every global frame

    def frame_keys(cols):
        codes = np.array([clip_code[c] for c in cols["clip"].astype(str)], np.int64)
        return offsets[codes] + cols["frame"].astype(np.int64)

    samples: dict[str, np.ndarray] = {}
    sample_clips: dict[str, np.ndarray] = {}

    def put(name, values, frame_key):
        samples[name] = np.asarray(values, np.float64)
        sample_clips[name] = (
            clip_keys[frame_clip[np.asarray(frame_key, np.int64)]]
            if len(values)
            else np.zeros(0, dtype=object)
        )

    if _nrows(tracks):
        tracks = dict(tracks)
        tracks["category"] = _categories(tracks["category"])
        tracks["_key"] = frame_keys(tracks)
    cat = tracks.get("category", np.zeros(0, dtype=object))
    key = tracks.get("_key", np.zeros(0, np.int64))
    border = tracks.get("touches_border", np.zeros(len(cat), bool)).astype(bool)

    sized = np.isin(cat, ("agent", "light")) & ~border
    area = tracks.get("area", np.zeros(len(cat)))
    sized &= np.isfinite(area) & (area > 0)
    put("sizes", area[sized], key[sized])

    road = _take(tracks, np.isin(cat, ("ego", "agent"))) if len(cat) else {}
    if road:
        finite = np.all(
            [np.isfinite(road[c].astype(float)) for c in ("x", "y", "heading", "length", "width")], 0
        )
        road = _take(road, finite)
        order = np.argsort(road["_key"], kind="stable")
        road = _take(road, order)
    rkey = road.get("_key", np.zeros(0, np.int64))
    per_frame_road = np.bincount(rkey, minlength=total_frames)
    lights_per_frame = np.bincount(key[cat == "light"], minlength=total_frames)
    put("density", per_frame_road + lights_per_frame, np.arange(total_frames))
    unknown_key = key[cat == "unknown"]
    put("unknown_per_frame", np.bincount(unknown_key, minlength=total_frames), np.arange(total_frames))

    i, j = _same_frame_pairs(rkey)
    centre = np.hypot(road["x"][i] - road["x"][j], road["y"][i] - road["y"][j]) if len(i) else np.zeros(0)
    min_centre = _per_frame_min(rkey[i], centre, total_frames)
    paired = np.nonzero(per_frame_road >= 2)[0]
    put("min_center_distance", min_centre[paired], paired)
    if len(i):
        corners = box_corners(*(road[c].astype(np.float64) for c in ("x", "y", "heading", "length", "width")))
        gap = box_gap(corners[i], corners[j])
    else:
        gap = np.zeros(0)
    min_gap = _per_frame_min(rkey[i], gap, total_frames)
    put("min_edge_distance", min_gap[paired], paired)

    agent = cat == "agent"
    for name, column in (("rel_speed", "rel_vx"), ("rel_accel", "rel_ax"), ("rel_speed_magnitude", "rel_speed"),
                         ("rel_accel_magnitude", "rel_accel")):
        values = tracks.get(column, np.full(len(cat), np.nan)).astype(np.float64)
        ok = agent & np.isfinite(values)
        put(name, values[ok], key[ok])

    for name, state in (("ego_speed_green", GREEN), ("ego_speed_red", RED)):
        values, keys = _ego_speed_near(lights, state, params.near_light_m, frame_keys)
        put(name, values, keys)

    safety = {
        "frames": total_frames,
        "collision_frames": int(np.sum(min_gap <= 0.0)),
        "collision_rate": float(np.mean(min_gap <= 0.0)) if total_frames else None,
        "red_light_violations": _red_light_violations(road, lights, frame_keys, params.lane_half_width_m),
    }
    safety["red_light_violations_per_clip"] = (
        safety["red_light_violations"] / len(clip_keys) if len(clip_keys) else None
    )
    permanence = _permanence(tracks, counts, params.split_gate_m)
    return SceneStats(samples, sample_clips, clip_keys, safety, permanence, total_frames)


def _ego_speed_near(lights: dict, state: int, near_m: float, frame_keys) -> tuple[np.ndarray, np.ndarray]:
    """Mean ego speed per frame over the lights of ``state`` within ``near_m``; one value per frame."""
    if not _nrows(lights):
        return np.zeros(0), np.zeros(0, np.int64)
    speed = lights["ego_speed"].astype(np.float64)
    near = (lights["state"].astype(int) == state) & (np.hypot(lights["x"], lights["y"]) <= near_m)
    near &= np.isfinite(speed)
    if not near.any():
        return np.zeros(0), np.zeros(0, np.int64)
    keys = frame_keys(_take(lights, near))
    uniq, inverse = np.unique(keys, return_inverse=True)
    total = np.bincount(inverse, weights=speed[near])
    return total / np.bincount(inverse), uniq


def _rows_by(keys: np.ndarray) -> dict:
    """key -> row indices, for the few look-ups that need a dictionary."""
    order = np.argsort(keys, kind="stable")
    uniq, starts = np.unique(keys[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    return {k: order[s:e] for k, s, e in zip(uniq.tolist(), starts, ends)}


def _red_light_violations(road: dict, lights: dict, frame_keys, half_width: float) -> int:
    if not _nrows(lights) or not _nrows(road):
        return 0
    lights = dict(lights)
    lights["_key"] = frame_keys(lights)
    red = lights["state"].astype(int) == RED
    if not red.any():
        return 0
    light_at = {
        (k, t): n for n, (k, t) in enumerate(zip(lights["_key"].tolist(), lights["track_id"].tolist()))
    }
    users = _rows_by(road["_key"])
    count = 0
    for n in np.nonzero(red)[0]:
        k, tid = int(lights["_key"][n]), lights["track_id"][n]
        nxt = light_at.get((k + 1, tid))
        if nxt is None or k not in users or k + 1 not in users:
            continue  # the light or the frame ends here (also at clip boundaries: keys are per clip)
        now, later = users[k], users[k + 1]
        later_by_id = {tid_: r for r, tid_ in zip(later, road["track_id"][later].tolist())}
        for r in now:
            r2 = later_by_id.get(road["track_id"][r])
            if r2 is None:
                continue
            h = float(road["heading"][r])
            axis, side = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
            before = np.array([lights["x"][n] - road["x"][r], lights["y"][n] - road["y"][r]])
            after = np.array([lights["x"][nxt] - road["x"][r2], lights["y"][nxt] - road["y"][r2]])
            if abs(before @ side) <= half_width and (before @ axis) * (after @ axis) < 0:
                count += 1
    return count


def _permanence(tracks: dict, counts: dict[str, int], gate: float) -> dict:
    """Births and deaths away from the border, split into splits/merges and hallucinations/vanishings."""
    out = {
        "tracks": 0,
        "born_away": 0,
        "died_away": 0,
        "splits": 0,
        "merges": 0,
        "hallucinated": 0,
        "vanished": 0,
        "born_away_rate": None,
        "died_away_rate": None,
        "long_track_share": None,
    }
    if not _nrows(tracks):
        return out
    ident = np.isin(tracks["category"], ("agent", "light"))
    cols = _take(tracks, ident)
    if not len(cols["_key"]):
        return out
    clips = cols["clip"].astype(str)
    border = cols.get("touches_border", np.zeros(len(clips), bool)).astype(bool)
    by_frame = _rows_by(cols["_key"])
    track_key = np.char.add(np.char.add(clips, "\x00"), cols["track_id"].astype(str))
    long_rows = 0
    for rows in _rows_by(track_key).values():
        rows = rows[np.argsort(cols["frame"][rows], kind="stable")]
        first, last = rows[0], rows[-1]
        out["tracks"] += 1
        if cols["frame"][last] - cols["frame"][first] + 1 >= LONG_TRACK_FRAMES:
            long_rows += len(rows)
        if cols["frame"][first] > 0 and not border[first]:
            out["born_away"] += 1
            near = _near_other(cols, by_frame.get(int(cols["_key"][first]) - 1, ()), first, gate)
            out["splits" if near else "hallucinated"] += 1
        if cols["frame"][last] < counts[clips[last]] - 1 and not border[last]:
            out["died_away"] += 1
            near = _near_other(cols, by_frame.get(int(cols["_key"][last]) + 1, ()), last, gate)
            out["merges" if near else "vanished"] += 1
    out["born_away_rate"] = out["born_away"] / out["tracks"]
    out["died_away_rate"] = out["died_away"] / out["tracks"]
    out["long_track_share"] = long_rows / len(clips)
    return out


def _near_other(cols: dict, rows, row: int, gate: float) -> bool:
    rows = [r for r in rows if cols["track_id"][r] != cols["track_id"][row]]
    if not rows:
        return False
    d = np.hypot(cols["x"][rows] - cols["x"][row], cols["y"][rows] - cols["y"][row])
    return bool(np.min(d) <= gate)
