"""The round trip: rasterize real scenes, extract them, and score the extraction against ``truth``.

Matching (per frame): ground-truth box centres vs detection centres, Euclidean distance in ego-frame
metres, Hungarian assignment, pairs farther apart than the gate (default 1.0 m) are not matches.

Border rule: only ground-truth boxes fully inside the frame (``agent_visible`` = 1) are scored; a
detection matched to a box cut by the border (or to an agent of type "other") is ignored, neither a
hit nor a false positive; so is an unmatched detection whose centre lies inside such a box (grown by
half the gate), since the centre of a cut box's visible part is not the box's centre. Lights are scored when their disc lies fully inside the frame.

Classes: non-ego vehicles (the headline figures), pedestrians, cyclists and the ego. An unmatched
detection is a false positive of the class its size suggests (under 1.2 x 1.2 m pedestrian, under
2.5 x 1.2 m cyclist, else vehicle). MOTA, IDF1 and id switches come from py-motmetrics
(``MOTAccumulator`` fed our own squared-distance matrix: its ``iou_matrix`` fails under NumPy 2 in
1.4.0 and is not needed). Speed and acceleration errors compare the detected track's relative speed /
acceleration with the same Savitzky-Golay dynamics applied to the ground-truth positions (same time
base), over matched pairs. ``ego_speed_rmse_mps`` checks the lights table's ego-speed estimate against
the ego's true speed (same smoothing of its world positions) in every frame with a light.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from vgtraj.extract.dynamics import relative_dynamics
from vgtraj.scenario import AgentType

log = logging.getLogger(__name__)

CLASSES = ("vehicle", "pedestrian", "cyclist", "ego")
_TYPE_CLASS = {int(AgentType.VEHICLE): "vehicle", int(AgentType.PEDESTRIAN): "pedestrian",
               int(AgentType.CYCLIST): "cyclist"}
FULLY_INSIDE = 0.999


@dataclass
class _ClassStats:
    accumulators: list = field(default_factory=list)
    tp: int = 0
    fp: int = 0
    gt: int = 0
    gt_tracks: int = 0
    sq_pos: list = field(default_factory=list)
    size_err: list = field(default_factory=list)
    speed_err: list = field(default_factory=list)
    accel_err: list = field(default_factory=list)


def _size_class(length: float, width: float) -> str:
    if length < 1.2 and width < 1.2:
        return "pedestrian"
    if length < 2.5 and width < 1.2:
        return "cyclist"
    return "vehicle"


class RoundTrip:
    """Accumulates per-clip comparisons; :meth:`summary` gives the figures of ``vgtraj roundtrip``."""

    def __init__(self, gate_m: float = 1.0, light_diameter_m: float = 2.0, failures: int = 0):
        import motmetrics  # noqa: F401  (fail early with the dependency named)

        self.gate = float(gate_m)
        self.light_radius = light_diameter_m / 2
        self.stats = {c: _ClassStats() for c in CLASSES}
        self.clips = self.frames = 0
        self.light_hits = self.light_scored = self.light_correct = 0
        self.keep_failures = failures
        self.failures: list[dict] = []  # (clip key, frame, kind, x, y) for strips
        self.ego_speed_err: list[float] = []

    def add(self, clip, result, ego_speed: np.ndarray | None = None) -> None:
        """Score one clip; ``ego_speed`` (m/s per frame, optional) checks the lights-based estimate."""
        import motmetrics as mm

        truth, meta = clip.truth, clip.meta
        if truth is None:
            raise ValueError(f"clip {clip.key} has no truth: the round trip needs real (rasterized) clips")
        self.clips += 1
        self.frames += clip.num_frames
        dt = 1.0 / float(meta.get("fps", 10.0))
        gt = _truth_tracks(truth, dt)
        det = result.tracks
        dcat = det["category"]
        is_obj = (dcat == "agent") | (dcat == "unknown")
        accs = {c: mm.MOTAccumulator(auto_id=False) for c in CLASSES}
        for c in CLASSES:
            cls_ids = gt["id"][gt["scored"] & (gt["cls"] == c)]
            self.stats[c].gt_tracks += len(np.unique(cls_ids))
        gframes = np.searchsorted(gt["frame"], np.arange(clip.num_frames + 1))
        dframes = np.searchsorted(det["frame"], np.arange(clip.num_frames + 1))
        for f in range(clip.num_frames):
            g = np.arange(gframes[f], gframes[f + 1])
            d = np.arange(dframes[f], dframes[f + 1])
            g_ego, g_obj = g[gt["is_ego"][g]], g[~gt["is_ego"][g]]
            d_ego, d_obj = d[dcat[d] == "ego"], d[is_obj[d]]
            pairs, unmatched = self._match(gt, g_obj, det, d_obj)
            per_class = {c: ([], [], []) for c in CLASSES}  # gt rows, det rows, matched (gi, di)
            for gi in g_obj:
                c = gt["cls"][gi]
                if gt["scored"][gi] and c in per_class:
                    per_class[c][0].append(gi)
            for gi, di in pairs:
                c = gt["cls"][gi]
                if gt["scored"][gi] and c in per_class:
                    per_class[c][1].append(di)
                    per_class[c][2].append((gi, di))
            dont_care = g_obj[~gt["scored"][g_obj] | (gt["cls"][g_obj] == "other")]
            for di in unmatched:
                if _inside_any(gt, dont_care, det["x"][di], det["y"][di], self.gate / 2):
                    continue  # the visible part of a cut (or unscored) box
                per_class[_size_class(det["length"][di], det["width"][di])][1].append(di)
                if self.keep_failures:
                    self._note(clip.key, f, "false positive", det["x"][di], det["y"][di])
            ego_pairs, _ = self._match(gt, g_ego, det, d_ego)
            per_class["ego"] = (list(g_ego), list(d_ego), ego_pairs)
            for c, (gis, dis, matched) in per_class.items():
                self._frame_update(accs[c], self.stats[c], f, gt, det, gis, dis, matched, clip.key)
        for c in CLASSES:
            self.stats[c].accumulators.append((clip.key, accs[c]))
        self._lights(truth, result, meta)
        if ego_speed is not None and len(result.lights["frame"]):
            est = result.lights["ego_speed"]
            ok = np.isfinite(est)
            self.ego_speed_err.extend((est[ok] - ego_speed[result.lights["frame"][ok]]).tolist())

    def _match(self, gt, g, det, d):
        """Hungarian on centre distance; returns matched (gt row, det row) pairs and unmatched det rows."""
        if not len(g) or not len(d):
            return [], list(d)
        dist = np.hypot(gt["x"][g][:, None] - det["x"][d][None], gt["y"][g][:, None] - det["y"][d][None])
        gi, di = linear_sum_assignment(np.where(dist <= self.gate, dist, 1e6))
        ok = dist[gi, di] <= self.gate
        pairs = list(zip(g[gi[ok]], d[di[ok]]))
        used = set(d[di[ok]].tolist())
        return pairs, [x for x in d if x not in used]

    def _frame_update(self, acc, st, f, gt, det, gis, dis, matched, key):
        gis, dis = np.asarray(gis, int), np.asarray(dis, int)
        dist2 = np.full((len(gis), len(dis)), np.nan)
        if len(gis) and len(dis):
            d2 = (gt["x"][gis][:, None] - det["x"][dis][None]) ** 2 + (gt["y"][gis][:, None] - det["y"][dis][None]) ** 2
            dist2 = np.where(d2 <= self.gate**2, d2, np.nan)
        acc.update(gt["id"][gis].tolist(), det["track_id"][dis].tolist(), dist2, frameid=f)
        st.gt += len(gis)
        st.tp += len(matched)
        st.fp += len(dis) - len(matched)
        for gi, di in matched:
            st.sq_pos.append((gt["x"][gi] - det["x"][di]) ** 2 + (gt["y"][gi] - det["y"][di]) ** 2)
            st.size_err.append(0.5 * (abs(det["length"][di] - gt["length"][gi]) / gt["length"][gi]
                                      + abs(det["width"][di] - gt["width"][gi]) / gt["width"][gi]))
            for errs, a, b in ((st.speed_err, det["rel_speed"][di], gt["rel_speed"][gi]),
                               (st.accel_err, det["rel_accel"][di], gt["rel_accel"][gi])):
                if np.isfinite(a) and np.isfinite(b):
                    errs.append(a - b)
        if self.keep_failures:
            hit = {gi for gi, _ in matched}
            for gi in gis:
                if gi not in hit:
                    self._note(key, f, "missed", gt["x"][gi], gt["y"][gi])

    def _note(self, key, frame, kind, x, y):
        if len(self.failures) < self.keep_failures:
            self.failures.append(dict(clip=key, frame=int(frame), kind=kind, x=float(x), y=float(y)))

    def _lights(self, truth, result, meta):
        h, w = int(meta["height"]), int(meta["width"])
        r = self.light_radius * min(float(meta["ppm_along"]), float(meta["ppm_across"]))
        col, row = truth["light_px_col"], truth["light_px_row"]
        scored = ((col - r >= 0) & (col + r <= w) & (row - r >= 0) & (row + r <= h) & (truth["light_state"] > 0))
        lt = result.lights
        for f in np.unique(truth["light_frame"][scored]):
            g = np.flatnonzero(scored & (truth["light_frame"] == f))
            d = np.flatnonzero(lt["frame"] == f)
            self.light_scored += len(g)
            if not len(d):
                continue
            dist = np.hypot(truth["light_x"][g][:, None] - lt["x"][d][None], truth["light_y"][g][:, None] - lt["y"][d][None])
            gi, di = linear_sum_assignment(np.where(dist <= self.gate, dist, 1e6))
            ok = dist[gi, di] <= self.gate
            self.light_hits += int(ok.sum())
            self.light_correct += int((truth["light_state"][g[gi[ok]]] == lt["state"][d[di[ok]]]).sum())

    def summary(self) -> dict:
        out = self._figures("vehicle")
        out = {"clips": self.clips, "frames": self.frames, **out}
        out["light_state_acc"] = (self.light_correct / self.light_hits) if self.light_hits else None
        out["light_recall"] = (self.light_hits / self.light_scored) if self.light_scored else None
        err = self.ego_speed_err
        out["ego_speed_rmse_mps"] = float(np.sqrt(np.mean(np.square(err)))) if err else None
        out["by_type"] = {c: self._figures(c) for c in ("pedestrian", "cyclist", "ego")}
        out["gate_m"] = self.gate
        return out

    def _figures(self, c: str) -> dict:
        import motmetrics as mm

        st = self.stats[c]
        mota = idf1 = None
        switches = 0
        accs = [a for _, a in st.accumulators if len(a.events)]
        if accs and st.gt:
            mh = mm.metrics.create()
            summary = mh.compute_many(accs, metrics=["mota", "idf1", "num_switches"], generate_overall=True,
                                      names=[f"c{i}" for i in range(len(accs))])
            row = summary.loc["OVERALL"]
            mota, idf1, switches = float(row["mota"]), float(row["idf1"]), int(row["num_switches"])

        def rms(v):
            return float(np.sqrt(np.mean(np.square(v)))) if len(v) else None

        return {
            "gt_objects": st.gt,
            "gt_tracks": st.gt_tracks,
            "precision": st.tp / (st.tp + st.fp) if st.tp + st.fp else None,
            "recall": st.tp / st.gt if st.gt else None,
            "mota": mota,
            "idf1": idf1,
            "id_switches": switches,
            "id_switches_per_100_tracks": 100.0 * switches / st.gt_tracks if st.gt_tracks else None,
            "pos_rmse_m": float(np.sqrt(np.mean(st.sq_pos))) if st.sq_pos else None,
            "size_rel_err": float(np.mean(st.size_err)) if st.size_err else None,
            "speed_rmse_mps": rms(st.speed_err),
            "accel_rmse_mps2": rms(st.accel_err),
        }


def _inside_any(gt, rows, x, y, margin) -> bool:
    """Whether (x, y) lies inside any of the ground-truth boxes ``rows`` (grown by ``margin``)."""
    if not len(rows):
        return False
    c, s = np.cos(gt["heading"][rows]), np.sin(gt["heading"][rows])
    dx, dy = x - gt["x"][rows], y - gt["y"][rows]
    u, v = dx * c + dy * s, -dx * s + dy * c
    return bool(((np.abs(u) <= gt["length"][rows] / 2 + margin) & (np.abs(v) <= gt["width"][rows] / 2 + margin)).any())


def _truth_tracks(truth: dict, dt: float) -> dict:
    """Truth agent columns, frame-sorted, with class, scoring flag and relative dynamics."""
    order = np.argsort(truth["agent_frame"], kind="stable")
    t = {k[6:]: np.asarray(v)[order] for k, v in truth.items() if k.startswith("agent_")}
    _, tid = np.unique(t["id"], return_inverse=True)
    dyn = relative_dynamics(t["frame"], tid, t["x"], t["y"], dt)
    t.update(dyn)
    t["is_ego"] = t["is_ego"].astype(bool)
    t["cls"] = np.array(["ego" if e else _TYPE_CLASS.get(int(k), "other") for e, k in zip(t["is_ego"], t["type"])])
    t["scored"] = t["visible"] >= FULLY_INSIDE
    t["id"] = tid  # motmetrics wants numeric ids
    return t


def save_failure_strips(failures: list[dict], clips: dict, out_dir, scale: int = 4, per_strip: int = 8) -> list[Path]:
    """PNG strips of failure frames (upscaled, marked: red circle = missed box, blue cross = false alarm)."""
    import cv2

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
                  extract_config=None, progress: bool = True) -> dict:
    """Rasterize every scene in ``inputs`` whole, extract it, and return :meth:`RoundTrip.summary`."""
    from tqdm import tqdm

    from vgtraj.extract import extract_clip
    from vgtraj.raster.config import load_raster_config
    from vgtraj.raster.render import SceneRenderer
    from vgtraj.sources import iter_scenarios

    cfg = load_raster_config(config)
    rt = RoundTrip(gate_m, cfg.light_diameter_m, failures=200 if failures_dir else 0)
    kept = {}
    for scenario in tqdm(iter_scenarios(inputs), desc="roundtrip", unit="scene", disable=not progress):
        renderer = SceneRenderer(scenario, cfg)
        clip = renderer.render(0, renderer.num_frames, seed, whole_scene=True)
        result = extract_clip(clip, extract_config)
        before = len(rt.failures)
        rt.add(clip, result, _ego_speed(renderer, 1.0 / cfg.fps))
        if failures_dir and len(rt.failures) > before:
            kept[clip.key] = clip
    summary = rt.summary()
    if failures_dir and rt.failures:
        paths = save_failure_strips(rt.failures, kept, failures_dir)
        summary["failure_strips"] = [str(p) for p in paths]
    return summary


def _ego_speed(renderer, dt: float) -> np.ndarray:
    """True ego speed per (resampled) frame, from its world positions with the extraction's smoothing."""
    n = len(renderer.ego_x)
    dyn = relative_dynamics(np.arange(n), np.zeros(n, int), renderer.ego_x, renderer.ego_y, dt)
    return dyn["rel_speed"]
