"""The round trip: rasterize real scenes, extract them, and score the extraction against ``truth``.

What is scored. Every ground-truth box is clipped to the frame (``cv2.intersectConvexConvex`` of the
box with the window, in ego-frame metres); its *visible part* is that polygon: its share of the box
area is the box's visibility, its centroid and moment-equivalent size are what a detection of it
should report (the detector only sees the visible pixels). Every non-ego road user (vehicle,
pedestrian, cyclist) with visibility >= ``min_visible`` (default 0.25) is scored, in three buckets:
``full`` (>= 0.999), ``ge_50`` ([0.5, 0.999)) and ``lt_50`` ([min_visible, 0.5)). Don't-care (neither
hit nor miss; a detection matched to one is ignored): type "other", and boxes below ``min_visible``.
Every other detection is a false positive. ``below_min_visible`` reports how many of the unscored
slivers are found anyway (recall, position error), since the statistics use every detection.
``scored_fraction`` = scored boxes / non-ego boxes at
least partly in the frame.

One matcher for every figure: per frame, Hungarian assignment of ground-truth visible centres to
detection centres (Euclidean, ego-frame metres, gate ``gate_m``), where continuing the previous
frame's pairing of a ground-truth track costs one gate less (CLEAR-MOT: a correspondence is kept
while it stays within the gate). Precision, recall, MOTA = 1 - (FN + FP + IDSW) / GT, id switches
(a scored track matched to another detected track than at its last match), IDF1 (best one-to-one
track pairing by matched frames), position and size errors all come from these pairs. A false
positive is attributed to the class its size suggests and to the visibility bucket of the nearest
ground-truth box in its frame (within 3 m; else ``full`` for a detection clear of the border and
``lt_50`` for one touching it). An unmatched detection inside a don't-care box is ignored too.

Dynamics: a matched detection's relative velocity along the ego heading (``rel_vx``, the signed
feature) and speed are compared with the same Savitzky-Golay dynamics on the true box centres.
Lights: scored when at least half the disc is inside the frame; matched like boxes; state accuracy
over matched lights. ``ego_speed_rmse_mps``: the lights table's ego speed against the ego's true
speed (same smoothing of its world positions), over the table's rows with an estimate (one per light
per frame, ``ego_speed_samples``); rows near a glitch in the recorded ego pose, where the truth is not
known, are left out and counted (``ego_speed_excluded_samples``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from vgtraj.extract.dynamics import relative_dynamics
from vgtraj.scenario import AgentType

log = logging.getLogger(__name__)

CLASSES = ("vehicle", "pedestrian", "cyclist")
BUCKETS = ("full", "ge_50", "lt_50")
_TYPE_CLASS = {int(AgentType.VEHICLE): "vehicle", int(AgentType.PEDESTRIAN): "pedestrian",
               int(AgentType.CYCLIST): "cyclist"}
FULLY_INSIDE = 0.999
FP_NEAR_M = 3.0


@dataclass
class _Tally:
    """Counts and errors of one slice (a class, a bucket, or everything)."""

    gt: int = 0
    tp: int = 0
    fp: int = 0
    switches: int = 0
    sq_pos: list = field(default_factory=list)
    size_err: list = field(default_factory=list)
    speed_err: list = field(default_factory=list)
    vx_err: list = field(default_factory=list)
    accel_err: list = field(default_factory=list)
    tracks: set = field(default_factory=set)

    def figures(self) -> dict:
        def rms(v):
            return float(np.sqrt(np.mean(np.square(v)))) if len(v) else None

        return {
            "gt_objects": self.gt, "gt_tracks": len(self.tracks), "tp": self.tp, "fp": self.fp,
            "fn": self.gt - self.tp,
            "precision": self.tp / (self.tp + self.fp) if self.tp + self.fp else None,
            "recall": self.tp / self.gt if self.gt else None,
            "mota": 1.0 - (self.gt - self.tp + self.fp + self.switches) / self.gt if self.gt else None,
            "id_switches": self.switches,
            "pos_rmse_m": rms(np.sqrt(self.sq_pos)) if self.sq_pos else None,
            "size_rel_err": float(np.mean(self.size_err)) if self.size_err else None,
            "speed_rmse_mps": rms(self.speed_err), "rel_vx_rmse_mps": rms(self.vx_err),
            "accel_rmse_mps2": rms(self.accel_err),
        }


def _size_class(length: float, width: float) -> str:
    if length < 1.2 and width < 1.2:
        return "pedestrian"
    if length < 2.5 and width < 1.2:
        return "cyclist"
    return "vehicle"


def _bucket(visible: float) -> str:
    return "full" if visible >= FULLY_INSIDE else ("ge_50" if visible >= 0.5 else "lt_50")


class RoundTrip:
    """Accumulates per-clip comparisons; :meth:`summary` gives the figures of ``vgtraj roundtrip``."""

    def __init__(self, gate_m: float = 1.0, light_diameter_m: float = 2.0, failures: int = 0,
                 min_visible: float = 0.25):
        self.gate = float(gate_m)
        self.min_visible = float(min_visible)
        self.light_radius = light_diameter_m / 2
        self.all = _Tally()
        self.by_class = {c: _Tally() for c in CLASSES}
        self.by_bucket = {b: _Tally() for b in BUCKETS}
        self.below_min = _Tally()  # boxes under min_visible: not scored, but how many are found is reported
        self.ego = _Tally()
        self.clips = self.frames = 0
        self.in_frame = 0  # non-ego boxes at least partly in the frame
        self.dont_care = {"other": 0, "below_min_visible": 0}
        self.pair_counts: dict[tuple, int] = {}  # (clip, gt track, det track) -> matched frames, for IDF1
        self.gt_rows = self.det_rows = 0
        self.light_hits = self.light_scored = self.light_correct = self.light_fp = 0
        self.keep_failures = failures
        self.failures: list[dict] = []  # (clip key, frame, kind, x, y) for strips
        self.ego_speed_err: list[float] = []
        self.ego_speed_excluded = 0  # estimates in frames whose recorded ego pose jumps

    def add(self, clip, result, ego_speed: np.ndarray | None = None) -> None:
        """Score one clip; ``ego_speed`` (m/s per frame, optional) checks the lights-based estimate."""
        truth, meta = clip.truth, clip.meta
        if truth is None:
            raise ValueError(f"clip {clip.key} has no truth: the round trip needs real (rasterized) clips")
        self.clips += 1
        self.frames += clip.num_frames
        dt = 1.0 / float(meta.get("fps", 10.0))
        gt = truth_boxes(truth, meta, dt)
        det = result.tracks
        dcat = det["category"]
        is_obj = (dcat == "agent") | (dcat == "unknown")
        non_ego = ~gt["is_ego"]
        self.in_frame += int(np.count_nonzero(non_ego & (gt["visible"] > 0)))
        self.dont_care["other"] += int(np.count_nonzero(non_ego & (gt["cls"] == "other") & (gt["visible"] > 0)))
        self.dont_care["below_min_visible"] += int(np.count_nonzero(
            non_ego & (gt["cls"] != "other") & (gt["visible"] > 0) & (gt["visible"] < self.min_visible)))
        scored = non_ego & (gt["cls"] != "other") & (gt["visible"] >= self.min_visible)
        sliver = non_ego & (gt["cls"] != "other") & (gt["visible"] > 0) & ~scored
        for i in np.flatnonzero(scored):
            for tally in self._tallies(gt["cls"][i], gt["bucket"][i]):
                tally.tracks.add((clip.key, int(gt["id"][i])))
        last_match: dict[int, int] = {}  # gt track -> det track at its last match
        gframes = np.searchsorted(gt["frame"], np.arange(clip.num_frames + 1))
        dframes = np.searchsorted(det["frame"], np.arange(clip.num_frames + 1))
        for f in range(clip.num_frames):
            g = np.arange(gframes[f], gframes[f + 1])
            d = np.arange(dframes[f], dframes[f + 1])
            g_obj, d_obj = g[non_ego[g]], d[is_obj[d]]
            pairs, unmatched = self._match(gt, g_obj, det, d_obj, last_match)
            matched_gt = set()
            self.below_min.gt += int(np.count_nonzero(sliver[g_obj]))
            for gi, di in pairs:
                if sliver[gi]:
                    self.below_min.tp += 1
                    _errors(self.below_min, gt, gi, det, di)
                if not scored[gi]:
                    continue  # don't-care: the detection is neither a hit nor a false positive
                matched_gt.add(gi)
                gid, did = int(gt["id"][gi]), int(det["track_id"][di])
                switch = gid in last_match and last_match[gid] != did
                last_match[gid] = did
                key = (clip.key, gid, did)
                self.pair_counts[key] = self.pair_counts.get(key, 0) + 1
                for tally in self._tallies(gt["cls"][gi], gt["bucket"][gi]):
                    tally.tp += 1
                    tally.switches += switch
                    _errors(tally, gt, gi, det, di)
            for gi in g_obj[scored[g_obj]]:
                for tally in self._tallies(gt["cls"][gi], gt["bucket"][gi]):
                    tally.gt += 1
                if gi not in matched_gt:
                    self._note(clip.key, f, "missed", gt["x"][gi], gt["y"][gi])
            self.gt_rows += int(np.count_nonzero(scored[g_obj]))
            dont_care = g_obj[~scored[g_obj]]
            for di in unmatched:
                if _inside_any(gt, dont_care, det["x"][di], det["y"][di]):
                    continue  # on a sliver or an "other" object: no defined answer
                bucket = self._fp_bucket(gt, g_obj, scored, det, di)
                for tally in self._tallies(_size_class(det["length"][di], det["width"][di]), bucket):
                    tally.fp += 1
                self.det_rows += 1
                self._note(clip.key, f, "false positive", det["x"][di], det["y"][di])
            self.det_rows += len(matched_gt)
            self._ego_frame(gt, g[gt["is_ego"][g]], det, d[dcat[d] == "ego"])
        self._lights(truth, result, meta)
        if ego_speed is not None and len(result.lights["frame"]):
            est, frames = result.lights["ego_speed"], result.lights["frame"]
            true = ego_speed[frames]
            ok = np.isfinite(est) & np.isfinite(true)
            self.ego_speed_excluded += int(np.count_nonzero(np.isfinite(est) & ~np.isfinite(true)))
            self.ego_speed_err.extend((est[ok] - true[ok]).tolist())

    def _tallies(self, cls: str, bucket: str):
        return self.all, self.by_class[cls], self.by_bucket[bucket]

    def _match(self, gt, g, det, d, last_match=None):
        """Hungarian on centre distance (continuations cost one gate less); (pairs, unmatched det rows)."""
        if not len(g) or not len(d):
            return [], list(d)
        dist = np.hypot(gt["x"][g][:, None] - det["x"][d][None], gt["y"][g][:, None] - det["y"][d][None])
        cost = dist.copy()
        if last_match:
            prev = np.array([last_match.get(int(i), -1) for i in gt["id"][g]])
            cost -= self.gate * (prev[:, None] == det["track_id"][d][None])
        gi, di = linear_sum_assignment(np.where(dist <= self.gate, cost, 1e6))
        ok = dist[gi, di] <= self.gate
        used = set(d[di[ok]].tolist())
        return list(zip(g[gi[ok]], d[di[ok]])), [x for x in d if x not in used]

    def _fp_bucket(self, gt, g_obj, scored, det, di) -> str:
        if len(g_obj):
            dist = np.hypot(gt["x"][g_obj] - det["x"][di], gt["y"][g_obj] - det["y"][di])
            k = int(dist.argmin())
            if dist[k] <= FP_NEAR_M and scored[g_obj[k]]:
                return gt["bucket"][g_obj[k]]
        return "lt_50" if det["touches_border"][di] else "full"

    def _ego_frame(self, gt, g_ego, det, d_ego) -> None:
        pairs, unmatched = self._match(gt, g_ego, det, d_ego)
        self.ego.gt += len(g_ego)
        self.ego.tp += len(pairs)
        self.ego.fp += len(unmatched)
        for gi, di in pairs:
            self.ego.sq_pos.append((gt["x"][gi] - det["x"][di]) ** 2 + (gt["y"][gi] - det["y"][di]) ** 2)

    def _note(self, key, frame, kind, x, y):
        if len(self.failures) < self.keep_failures:
            self.failures.append(dict(clip=key, frame=int(frame), kind=kind, x=float(x), y=float(y)))

    def _lights(self, truth, result, meta):
        h, w = int(meta["height"]), int(meta["width"])
        r = self.light_radius * min(float(meta["ppm_along"]), float(meta["ppm_across"]))
        col, row = truth["light_px_col"], truth["light_px_row"]
        scored = (disc_visible(col, row, r, w, h) >= 0.5) & (truth["light_state"] > 0)
        lt = result.lights
        for f in np.unique(np.concatenate([truth["light_frame"], lt["frame"]])):
            g = np.flatnonzero(truth["light_frame"] == f)
            d = np.flatnonzero(lt["frame"] == f)
            self.light_scored += int(np.count_nonzero(scored[g]))
            gi = di = np.zeros(0, int)
            if len(g) and len(d):
                dist = np.hypot(truth["light_x"][g][:, None] - lt["x"][d][None],
                                truth["light_y"][g][:, None] - lt["y"][d][None])
                gi, di = linear_sum_assignment(np.where(dist <= self.gate, dist, 1e6))
                ok = dist[gi, di] <= self.gate
                gi, di = gi[ok], di[ok]
            hit = scored[g[gi]]
            self.light_hits += int(hit.sum())
            self.light_correct += int((truth["light_state"][g[gi[hit]]] == lt["state"][d[di[hit]]]).sum())
            self.light_fp += len(d) - len(di)  # matched to an unscored (mostly hidden) disc: not counted

    def idf1(self) -> float | None:
        """2 IDTP / (GT + DET) with IDTP from the best one-to-one pairing of tracks by matched frames."""
        if not self.gt_rows:
            return None
        by_clip: dict[str, list] = {}
        for (clip, g, d), n in self.pair_counts.items():
            by_clip.setdefault(clip, []).append((g, d, n))
        idtp = 0
        for rows in by_clip.values():
            gs = sorted({r[0] for r in rows})
            ds = sorted({r[1] for r in rows})
            m = np.zeros((len(gs), len(ds)))
            for g, d, n in rows:
                m[gs.index(g), ds.index(d)] = n
            gi, di = linear_sum_assignment(-m)
            idtp += int(m[gi, di].sum())
        return 2 * idtp / (self.gt_rows + self.det_rows)

    def summary(self) -> dict:
        out = {"clips": self.clips, "frames": self.frames, **self.all.figures()}
        out["idf1"] = self.idf1()
        out["scored_fraction"] = self.all.gt / self.in_frame if self.in_frame else None
        out["boxes_in_frame"] = self.in_frame
        out["dont_care"] = dict(self.dont_care)
        out["min_visible"] = self.min_visible
        out["by_visibility"] = {b: t.figures() for b, t in self.by_bucket.items()}
        below = self.below_min.figures()  # not scored: recall and errors only (a false positive has no bucket)
        out["below_min_visible"] = {k: below[k] for k in ("gt_objects", "tp", "recall", "pos_rmse_m",
                                                          "speed_rmse_mps", "rel_vx_rmse_mps")}
        out["by_type"] = {c: t.figures() for c, t in self.by_class.items()}
        out["by_type"]["ego"] = self.ego.figures()
        out["light_state_acc"] = (self.light_correct / self.light_hits) if self.light_hits else None
        out["light_recall"] = (self.light_hits / self.light_scored) if self.light_scored else None
        out["lights_scored"] = self.light_scored
        out["light_false_positives"] = self.light_fp
        err = self.ego_speed_err
        out["ego_speed_rmse_mps"] = float(np.sqrt(np.mean(np.square(err)))) if err else None
        out["ego_speed_samples"] = len(err)
        out["ego_speed_excluded_samples"] = self.ego_speed_excluded
        out["gate_m"] = self.gate
        return out


def _errors(tally: _Tally, gt, gi, det, di) -> None:
    tally.sq_pos.append((gt["x"][gi] - det["x"][di]) ** 2 + (gt["y"][gi] - det["y"][di]) ** 2)
    tally.size_err.append(0.5 * (abs(det["length"][di] - gt["length"][gi]) / gt["length"][gi]
                                 + abs(det["width"][di] - gt["width"][gi]) / gt["width"][gi]))
    for errs, a, b in ((tally.speed_err, det["rel_speed"][di], gt["rel_speed"][gi]),
                       (tally.vx_err, det["rel_vx"][di], gt["rel_vx"][gi]),
                       (tally.accel_err, det["rel_accel"][di], gt["rel_accel"][gi])):
        if np.isfinite(a) and np.isfinite(b):
            errs.append(a - b)


def _inside_any(gt, rows, x, y) -> bool:
    """Whether (x, y) lies inside any of the whole ground-truth boxes ``rows``."""
    if not len(rows):
        return False
    c, s = np.cos(gt["heading"][rows]), np.sin(gt["heading"][rows])
    dx, dy = x - gt["box_x"][rows], y - gt["box_y"][rows]
    u, v = dx * c + dy * s, -dx * s + dy * c
    return bool(((np.abs(u) <= gt["box_length"][rows] / 2) & (np.abs(v) <= gt["box_width"][rows] / 2)).any())


def visible_parts(x, y, heading, length, width, half_along: float, half_across: float):
    """Each box clipped to the window |x| <= half_along, |y| <= half_across (ego-frame metres).

    Returns (visible share of the area, centroid x, centroid y, moment-equivalent length, width) of the
    clipped polygon; a box outside the window has share 0 and keeps its own centre and size.
    """
    n = len(x)
    share = np.zeros(n)
    cx, cy = np.asarray(x, np.float64).copy(), np.asarray(y, np.float64).copy()
    ln, wd = np.asarray(length, np.float64).copy(), np.asarray(width, np.float64).copy()
    window = np.array([[-half_along, -half_across], [half_along, -half_across], [half_along, half_across],
                       [-half_along, half_across]], np.float32)
    c, s = np.cos(heading), np.sin(heading)
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], np.float64)
    for i in range(n):
        u, v = signs[:, 0] * length[i] / 2, signs[:, 1] * width[i] / 2
        box = np.stack([x[i] + u * c[i] - v * s[i], y[i] + u * s[i] + v * c[i]], 1)
        if (np.abs(box[:, 0]) <= half_along).all() and (np.abs(box[:, 1]) <= half_across).all():
            share[i] = 1.0
            continue
        area, poly = cv2.intersectConvexConvex(box.astype(np.float32), window)
        full = float(length[i] * width[i])
        if poly is None or area <= 0 or full <= 0:
            continue
        share[i] = min(area / full, 1.0)
        m = cv2.moments(poly.reshape(-1, 1, 2).astype(np.float32))
        if m["m00"] <= 1e-9:
            continue
        cx[i], cy[i] = m["m10"] / m["m00"], m["m01"] / m["m00"]
        mu20, mu02, mu11 = (m[k] / m["m00"] for k in ("mu20", "mu02", "mu11"))
        half = np.sqrt(max((mu20 - mu02) ** 2 / 4 + mu11**2, 0.0))
        l1, l2 = (mu20 + mu02) / 2 + half, max((mu20 + mu02) / 2 - half, 1e-12)
        aspect = np.sqrt(l1 / l2)
        ln[i], wd[i] = np.sqrt(area * aspect), np.sqrt(area / aspect)
    return share, cx, cy, ln, wd


def disc_visible(col, row, radius: float, width: int, height: int, samples: int = 32) -> np.ndarray:
    """Share of each disc (pixel centre, radius in px) inside the [0, width] x [0, height] frame."""
    col, row = np.asarray(col, np.float64), np.asarray(row, np.float64)
    if not col.size:
        return np.zeros(0)
    g = (np.arange(samples) + 0.5) / samples * 2 - 1
    u, v = np.meshgrid(g, g)
    inside = u**2 + v**2 <= 1
    u, v = u[inside] * radius, v[inside] * radius
    pc, pr = col[:, None] + u[None], row[:, None] + v[None]
    return ((pc >= 0) & (pc <= width) & (pr >= 0) & (pr <= height)).mean(1)


def truth_boxes(truth: dict, meta: dict, dt: float) -> dict:
    """Truth agent columns, frame-sorted, with class, visible part, bucket and true relative dynamics.

    ``x``/``y``/``length``/``width`` become the visible part's (what the detector can see);
    the dynamics stay those of the whole box (the object's motion).
    """
    order = np.argsort(truth["agent_frame"], kind="stable")
    t = {k[6:]: np.asarray(v)[order] for k, v in truth.items() if k.startswith("agent_")}
    _, tid = np.unique(t["id"], return_inverse=True)
    t.update(relative_dynamics(t["frame"], tid, t["x"], t["y"], dt))
    for k in ("x", "y", "length", "width"):
        t[f"box_{k}"] = t[k].astype(np.float64)
    half_along = int(meta["height"]) / 2 / float(meta["ppm_along"])
    half_across = int(meta["width"]) / 2 / float(meta["ppm_across"])
    t["visible"], t["x"], t["y"], t["length"], t["width"] = visible_parts(
        t["x"].astype(np.float64), t["y"].astype(np.float64), t["heading"].astype(np.float64),
        t["length"].astype(np.float64), t["width"].astype(np.float64), half_along, half_across)
    t["is_ego"] = t["is_ego"].astype(bool)
    t["cls"] = np.array(["ego" if e else _TYPE_CLASS.get(int(k), "other") for e, k in zip(t["is_ego"], t["type"])])
    t["bucket"] = np.array([_bucket(v) for v in t["visible"]])
    t["id"] = tid
    return t


def save_failure_strips(failures: list[dict], clips: dict, out_dir, scale: int = 4, per_strip: int = 8) -> list[Path]:
    """PNG strips of failure frames (upscaled, marked: red circle = missed box, blue cross = false alarm)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    by_clip: dict[str, list[dict]] = {}
    for fail in failures:
        by_clip.setdefault(fail["clip"], []).append(fail)
    for key, items in by_clip.items():
        clip = clips.get(key)
        if clip is None:
            continue
        frames = sorted({it["frame"] for it in items})[:per_strip]
        h, w = clip.height, clip.width
        tiles = []
        for f in frames:
            img = cv2.resize(clip.frames[f][..., ::-1], (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
            for it in items:
                if it["frame"] != f:
                    continue
                col = (w / 2 - it["y"] * clip.meta["ppm_across"]) * scale
                row = (h / 2 - it["x"] * clip.meta["ppm_along"]) * scale
                centre = (int(col), int(row))
                if it["kind"] == "missed":
                    cv2.circle(img, centre, 3 * scale, (0, 0, 255), 1)
                else:
                    cv2.drawMarker(img, centre, (255, 0, 0), cv2.MARKER_CROSS, 4 * scale, 1)
            cv2.putText(img, str(f), (2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
            tiles.append(np.pad(img, ((0, 0), (0, 4), (0, 0)), constant_values=128))
        path = out / f"{key}.png"
        cv2.imwrite(str(path), np.concatenate(tiles, axis=1))
        paths.append(path)
    return paths


def run_roundtrip(inputs, config="paper", gate_m: float = 1.0, seed: int = 0, failures_dir=None,
                  extract_config=None, progress: bool = True, min_visible: float = 0.25,
                  lights_every_m: float | None = None) -> dict:
    """Rasterize every scene in ``inputs`` whole, extract it, and return :meth:`RoundTrip.summary`.

    ``lights_every_m``: also place signals along each ego path (``with_path_lights``), for scenes
    whose own signals never come into view; the summary says so (``lights_added``).
    """
    from tqdm import tqdm

    from vgtraj.extract import extract_clip
    from vgtraj.raster.config import load_raster_config
    from vgtraj.raster.render import SceneRenderer
    from vgtraj.sources import iter_scenarios

    cfg = load_raster_config(config)
    rt = RoundTrip(gate_m, cfg.light_diameter_m, failures=200 if failures_dir else 0, min_visible=min_visible)
    kept = {}
    for scenario in tqdm(iter_scenarios(inputs), desc="roundtrip", unit="scene", disable=not progress):
        if lights_every_m:
            scenario = with_path_lights(scenario, lights_every_m, seed)
        renderer = SceneRenderer(scenario, cfg)
        clip = renderer.render(0, renderer.num_frames, seed, whole_scene=True)
        result = extract_clip(clip, extract_config)
        before = len(rt.failures)
        rt.add(clip, result, _ego_speed(renderer, 1.0 / cfg.fps))
        if failures_dir and len(rt.failures) > before:
            kept[clip.key] = clip
    summary = rt.summary()
    summary["lights_added"] = {"every_m": lights_every_m} if lights_every_m else None
    if failures_dir and rt.failures:
        paths = save_failure_strips(rt.failures, kept, failures_dir)
        summary["failure_strips"] = [str(p) for p in paths]
    return summary


def with_path_lights(scenario, every_m: float, seed: int = 0, lateral_m: float = 3.0):
    """The scenario with signals beside its ego's path every ``every_m`` metres (states cycling).

    For validating light detection and the lights-based ego speed on real ego motion where the
    recorded signals never enter the 20 x 10 m window: each light sits ``lateral_m`` to the left of
    a point of the ego's path (inside the window's half-width), and cycles red/green/yellow with a
    random phase.
    """
    import dataclasses

    ego = scenario.ego
    valid = scenario.valid[ego]
    x, y, h = scenario.x[ego][valid], scenario.y[ego][valid], scenario.heading[ego][valid]
    path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    marks = np.arange(every_m / 2, path[-1], every_m)
    if not len(marks):
        return scenario
    k = np.searchsorted(path, marks).clip(0, len(x) - 1)
    pos = np.stack([x[k] - lateral_m * np.sin(h[k]), y[k] + lateral_m * np.cos(h[k])], 1).astype(np.float32)
    rng = np.random.default_rng(seed)
    period = 60  # frames per red/green/yellow cycle
    phase = rng.integers(0, period, len(marks))[:, None] + np.arange(scenario.num_frames)[None]
    cycle = np.array([1] * 25 + [3] * 25 + [2] * 10, np.int8)  # red, green, yellow
    states = cycle[phase % period]
    return dataclasses.replace(
        scenario, lights_pos=np.concatenate([scenario.lights_pos.reshape(-1, 2), pos]).astype(np.float32),
        lights_state=np.concatenate([scenario.lights_state.reshape(-1, scenario.num_frames), states]),
        lights_raw=None)


def _ego_speed(renderer, dt: float, max_jerk_mps2: float = 10.0) -> np.ndarray:
    """True ego speed per (resampled) frame, from its world positions with the extraction's smoothing.

    Frames near a recording glitch (the pose jumps: a second difference of the positions implying more
    than ``max_jerk_mps2``, as nuScenes has in a scene's last frames) are NaN: the truth there is not
    known, and the speed estimate sees the same jump. Excluded: half a velocity window either side.
    """
    from vgtraj.extract.dynamics import DynamicsConfig

    n = len(renderer.ego_x)
    dyn = relative_dynamics(np.arange(n), np.zeros(n, int), renderer.ego_x, renderer.ego_y, dt)
    speed = dyn["rel_speed"].copy()
    if n >= 3:
        p = np.stack([renderer.ego_x, renderer.ego_y], 1)
        jump = np.flatnonzero(np.linalg.norm(p[2:] - 2 * p[1:-1] + p[:-2], axis=1) / dt**2 > max_jerk_mps2) + 1
        half = int(round(DynamicsConfig().velocity_window_s / dt)) // 2 + 1
        for k in jump:
            speed[max(0, k - half):k + half + 1] = np.nan
    return speed
