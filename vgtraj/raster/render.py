"""Scenario -> BEV clip: ego-centred, ego-up occupancy frames with exact (non-antialiased) colours.

Why it is fast (target >= 10k frames/s in one process at 96x54 on real scenes, every map feature drawn;
`vgtraj bench raster` measures it):

* The static map is drawn once per *tile* (``map_tile_m`` of the ego's path) into a single-channel
  canvas at ``map_supersample`` x the output resolution, aligned with that stretch of path so it covers
  little more than the frames' windows; each frame is then one ``cv2.warpAffine`` with nearest
  sampling, which equals point-sampling the lanes at the pixel centres to within 1/(2*supersample) px
  and never invents colours. Lane polylines are simplified once per scene (thick cv2 lines overdraw a
  round joint at every vertex).
* Agents and lights are transformed, culled and scan-converted for the whole clip at once with numpy
  (``vgtraj.raster.spans``) and written into one label image, which becomes RGB in a single palette
  lookup (made only when the clip's RGB frames are asked for; the writer stores the labels as a
  paletted PNG). Geometry stays in floating point until the pixel-centre test, so a box creeping 0.1 px per
  frame moves its edges when they cross pixel centres, never in jittering 1-px jumps; OpenCV's own
  fills were not used because they also paint every pixel an edge touches (~1 px too large, and the
  excess depends on the sub-pixel phase).

Geometry follows ``vgtraj.shards.clip``: col = W/2 - y*ppm_across, row = H/2 - x*ppm_along, pixel (r, c)
covers [c, c+1) x [r, r+1). A pixel takes a box's colour when its centre lies inside the box; later
boxes cover earlier ones, the ego covers other agents and lights cover everything. ``agent_visible`` is
the share of the box's area inside the frame (occlusion by other boxes or lights is not subtracted).
``agent_px_angle`` is the box heading in the image, counter-clockwise from the +column axis with rows
pointing down (an agent facing the ego's way has pi/2); ``agent_px_length/width`` are the box sides in
pixels.
"""

from __future__ import annotations

from collections import OrderedDict

import cv2
import numpy as np

from vgtraj.raster.colors import agent_colors
from vgtraj.raster.config import RasterConfig
from vgtraj.raster.resample import ego_track, resample, wrap_angle
from vgtraj.raster.spans import disc_spans, paint_spans, quad_spans
from vgtraj.scenario import Scenario
from vgtraj.shards.clip import Clip

SHIFT = 8  # fractional bits of cv2 vertex coordinates (lane polylines on the map canvas)
_ONE = float(1 << SHIFT)
BACKGROUND, LANE, EGO, RED, YELLOW, GREEN = range(6)  # labels; agents get FIRST_AGENT + k
FIRST_AGENT = 6
_PALETTE_LABELS = {"background": BACKGROUND, "lane": LANE, "ego": EGO, "red": RED, "yellow": YELLOW, "green": GREEN}
_TILE_CACHE = 4


class SceneRenderer:
    """Per-scene state (resampled arrays, lane boxes, map tiles) shared by all clips of one scene."""

    def __init__(self, scenario: Scenario, config: RasterConfig):
        self.config = config
        self.source_dt = scenario.dt
        self.scene = sc = resample(scenario, config.fps)
        self.ego_x, self.ego_y, self.ego_h, self.ego_valid = ego_track(sc)
        self.agent_radius = 0.5 * np.hypot(sc.length.max(1), sc.width.max(1))  # for culling: largest box
        h, w = config.height, config.width
        self.half_along, self.half_across = h / 2 / config.ppm_along, w / 2 / config.ppm_across
        self.scale = max(config.ppm_along, config.ppm_across) * config.map_supersample  # canvas px per m
        self.margin = float(np.hypot(self.half_along, self.half_across)) + config.lane_width_m + 2 / self.scale
        self._prepare_lanes(sc)
        self.tiles = _tile_frames(self.ego_x, self.ego_y, config.map_tile_m)
        self._canvases: OrderedDict[int, tuple[np.ndarray, float, float, float]] = OrderedDict()

    @property
    def num_frames(self) -> int:
        return self.scene.num_frames

    # ---- static map -------------------------------------------------------------------------------
    def _prepare_lanes(self, sc: Scenario) -> None:
        """Keep the lanes near the ego's path, simplified to half a canvas pixel, concatenated with boxes.

        Map polylines are densely sampled (WOMD: every ~0.5 m); thick cv2 lines overdraw a round joint at
        every vertex, so dropping collinear vertices makes tile drawing several times cheaper. Only lanes
        within reach of some frame are simplified (a WOMD map spans far more than one ego path).
        """
        keep = self.config.lane_types
        lanes = [p for p, kind in zip(sc.lanes, sc.lane_types) if len(p) and (keep is None or kind in keep)]
        points, starts, ends, box = _pack(lanes)
        reach = self.margin + self.config.lane_width_m
        near = ((box[:, 0] <= self.ego_x.max() + reach) & (box[:, 2] >= self.ego_x.min() - reach)
                & (box[:, 1] <= self.ego_y.max() + reach) & (box[:, 3] >= self.ego_y.min() - reach))
        origin = np.array([self.ego_x[0], self.ego_y[0]])
        local = (points - origin).astype(np.float32)  # relative: float32 world coordinates lose millimetres
        eps = 0.5 / self.scale
        simple = []
        for i in np.flatnonzero(near):
            p = local[starts[i]:ends[i]]
            simple.append(cv2.approxPolyDP(p.reshape(-1, 1, 2), eps, False).reshape(-1, 2) if len(p) > 2 else p)
        self.lane_points, self.lane_starts, self.lane_ends, self.lane_boxes = _pack(simple)
        self.lane_points += origin
        self.lane_boxes += np.tile(origin, 2)

    def _canvas(self, tile: int) -> tuple[np.ndarray, float, float, float]:
        """Label canvas (background 0, lane 1) of one tile, oriented along the tile's stretch of path so it
        covers little more than the frames' windows, with its frame: (canvas, x0, y_top, angle)."""
        if tile in self._canvases:
            self._canvases.move_to_end(tile)
            return self._canvases[tile]
        a, b = self.tiles[tile], self.tiles[tile + 1]
        dx, dy = self.ego_x[b - 1] - self.ego_x[a], self.ego_y[b - 1] - self.ego_y[a]
        angle = float(np.arctan2(dy, dx)) if np.hypot(dx, dy) > 1.0 else float(self.ego_h[a])
        ct, st = np.cos(angle), np.sin(angle)
        # every frame's window (plus slack for nearest sampling) in the tile frame X' = R(-angle) X
        slack = 2.0 / self.scale
        ca, cc = self.half_along + slack, self.half_across + slack
        c, sn = np.cos(self.ego_h[a:b] - angle), np.sin(self.ego_h[a:b] - angle)
        ex, ey = ct * self.ego_x[a:b] + st * self.ego_y[a:b], -st * self.ego_x[a:b] + ct * self.ego_y[a:b]
        reach_x = np.abs(c) * ca + np.abs(sn) * cc
        reach_y = np.abs(sn) * ca + np.abs(c) * cc
        x0, x1 = float((ex - reach_x).min()), float((ex + reach_x).max())
        y0, y1 = float((ey - reach_y).min()), float((ey + reach_y).max())
        s = self.scale
        canvas = np.zeros((int(np.ceil((y1 - y0) * s)) + 1, int(np.ceil((x1 - x0) * s)) + 1), np.uint8)
        # lanes whose band can reach the canvas: world box of the canvas corners, grown by half a lane
        gx = np.array([x0, x1, x1, x0]) * ct - np.array([y0, y0, y1, y1]) * st
        gy = np.array([x0, x1, x1, x0]) * st + np.array([y0, y0, y1, y1]) * ct
        pad = self.config.lane_width_m / 2 + slack
        box = self.lane_boxes
        near = np.flatnonzero(
            (box[:, 0] <= gx.max() + pad) & (box[:, 2] >= gx.min() - pad)
            & (box[:, 1] <= gy.max() + pad) & (box[:, 3] >= gy.min() - pad)
        ) if len(box) else []
        if len(near):
            px, py = self.lane_points[:, 0], self.lane_points[:, 1]
            fixed = np.empty(self.lane_points.shape, np.int32)
            fixed[:, 0] = np.rint(((ct * px + st * py - x0) * s - 0.5) * _ONE)
            fixed[:, 1] = np.rint(((y1 - (-st * px + ct * py)) * s - 0.5) * _ONE)
            pts = [fixed[self.lane_starts[i]:self.lane_ends[i]] for i in near]
            # cv2 paints a thick line out to ceil(t/2) + 0.5 px from its centre (pixels it touches count),
            # so pick the even t that puts that edge nearest half the lane width
            thickness = 2 * max(1, int(round(self.config.lane_width_m / 2 * s - 0.5)))
            cv2.polylines(canvas, pts, False, LANE, thickness=thickness, lineType=cv2.LINE_8, shift=SHIFT)
        self._canvases[tile] = entry = (canvas, x0, y1, angle)
        if len(self._canvases) > _TILE_CACHE:
            self._canvases.popitem(last=False)
        return entry

    def _draw_map(self, frames: np.ndarray) -> np.ndarray:
        """Map labels of ``frames`` as one tall image [T*H, W]: one warp per frame, matrices built at once."""
        cfg = self.config
        h, w, s = cfg.height, cfg.width, self.scale
        tile_of = np.searchsorted(self.tiles, frames, side="right") - 1
        first = int(tile_of[0])
        canvases = [self._canvas(k) for k in range(first, int(tile_of[-1]) + 1)]
        x0, y_top, angle = np.array([c[1:] for c in canvases])[tile_of - first].T
        # ego pose in each frame's tile frame (rotated by -angle)
        ct, st = np.cos(angle), np.sin(angle)
        ex = ct * self.ego_x[frames] + st * self.ego_y[frames]
        ey = -st * self.ego_x[frames] + ct * self.ego_y[frames]
        c, sn = np.cos(self.ego_h[frames] - angle), np.sin(self.ego_h[frames] - angle)
        # destination pixel (j, i) has its centre at ego-frame x = (h/2 - 0.5 - i)/ppm_along,
        # y = (w/2 - 0.5 - j)/ppm_across; tile-frame X = ex + c*x - sn*y, Y = ey + sn*x + c*y;
        # canvas index u = (X - x0)*s - 0.5, v = (y_top - Y)*s - 0.5 (cv2 puts pixel centres on integers).
        ka, kc = s / cfg.ppm_along, s / cfg.ppm_across
        x_c, y_c = (h / 2 - 0.5) / cfg.ppm_along, (w / 2 - 0.5) / cfg.ppm_across
        m = np.empty((len(frames), 2, 3))
        m[:, 0, 0], m[:, 0, 1] = sn * kc, -c * ka
        m[:, 1, 0], m[:, 1, 1] = c * kc, sn * ka
        m[:, 0, 2] = s * (ex + c * x_c - sn * y_c - x0) - 0.5
        m[:, 1, 2] = s * (y_top - ey - sn * x_c - c * y_c) - 0.5
        flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
        codes = np.empty((len(frames) * h, w), np.uint8)
        for k, tile in enumerate((tile_of - first).tolist()):
            cv2.warpAffine(canvases[tile][0], m[k], (w, h), dst=codes[k * h:(k + 1) * h], flags=flags,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=BACKGROUND)
        return codes

    # ---- clips ------------------------------------------------------------------------------------
    def render(self, start: int = 0, num_frames: int | None = None, seed: int = 0, *, clip_id: str | None = None,
               turning: bool | None = None, whole_scene: bool = False, with_truth: bool = True) -> Clip:
        """Frames [start, start+num_frames) of the (resampled) scene as a Clip with truth and meta."""
        cfg, sc = self.config, self.scene
        if num_frames is None:
            num_frames = min(cfg.clip_frames, sc.num_frames - start)
        if not (0 <= start and num_frames > 0 and start + num_frames <= sc.num_frames):
            raise ValueError(f"window [{start}, {start + num_frames}) outside scene of {sc.num_frames} frames")
        frames = np.arange(start, start + num_frames)
        t = num_frames
        h, w = cfg.height, cfg.width
        agents = self._agents(frames)
        drawn = np.unique(agents["index"][agents["index"] != sc.ego])
        order = np.concatenate([drawn, [sc.ego]])
        label_of = np.zeros(sc.num_agents, np.int64)
        label_of[drawn] = FIRST_AGENT + np.arange(len(drawn))
        label_of[sc.ego] = EGO
        lut = np.zeros((max(256, FIRST_AGENT + len(drawn)), 3), np.uint8)
        for name, label in _PALETTE_LABELS.items():
            lut[label] = cfg.palette[name]
        lut[FIRST_AGENT:FIRST_AGENT + len(drawn)] = agent_colors(len(drawn), seed, cfg.palette)
        labels = self._draw_map(frames)
        if len(lut) > 256:  # more agents in one clip than uint8 labels can name
            labels = labels.astype(np.uint16)
        flat = labels.reshape(-1)
        frame_base = np.arange(t, dtype=np.int64) * (h * w)
        # pairs are sorted by frame with the ego last, and numpy writes repeated indices in order,
        # so later boxes (and the ego) win where boxes overlap
        paint_spans(flat, quad_spans(agents["col"], agents["row"], h, w), w, frame_base[agents["frame"]],
                    label_of[agents["index"]].astype(labels.dtype))
        lights = self._lights(frames)
        radius = cfg.light_diameter_m / 2 * min(cfg.ppm_along, cfg.ppm_across)
        paint_spans(flat, disc_spans(lights["px_col"], lights["px_row"], radius, h, w), w,
                    frame_base[lights["frame"]], np.array([0, RED, YELLOW, GREEN], labels.dtype)[lights["state"]])
        if labels.dtype == np.uint8:  # RGB frames are made from these only if someone asks (Clip.frames)
            rgb, indexed = None, (labels.reshape(t, h, w), lut)
        else:
            rgb, indexed = np.take(lut, labels, axis=0).reshape(t, h, w, 3), None
        ids = sc.agent_ids
        meta = {
            "clip_id": clip_id or f"{sc.id}_{start:05d}",
            "source": sc.source,
            "scenario_id": sc.id,
            "height": h, "width": w,
            "ppm_along": cfg.ppm_along, "ppm_across": cfg.ppm_across,
            "fps": cfg.fps,
            "num_frames": t,
            "window_start": int(round(start / cfg.fps / self.source_dt)),
            "window_start_s": round(start / cfg.fps, 6),
            "window_m": [round(v, 6) for v in cfg.window_m],
            "lane_width_m": cfg.lane_width_m,
            "light_diameter_m": cfg.light_diameter_m,
            "whole_scene": bool(whole_scene),
            "turning": None if turning is None else bool(turning),
            "seed": int(seed),
            "raster_config": cfg.name,
            "agent_colors": {str(ids[i]): lut[label_of[i]].tolist() for i in order},
            "palette": {k: list(v) for k, v in cfg.palette.items()},
        }
        truth = self._truth(agents, lights) if with_truth else None
        return Clip(key=_safe_key(meta["clip_id"]), frames=rgb, meta=meta, truth=truth, indexed=indexed)

    def _agents(self, frames: np.ndarray) -> dict:
        """Every (frame, agent) whose box touches the frame, with ego-frame and pixel geometry."""
        cfg, sc = self.config, self.scene
        sl = slice(int(frames[0]), int(frames[-1]) + 1)  # windows are contiguous: views, not copies
        ex, ey, eh = self.ego_x[sl], self.ego_y[sl], self.ego_h[sl]
        c, s = np.cos(eh), np.sin(eh)
        dx, dy = sc.x[:, sl] - ex, sc.y[:, sl] - ey
        xe, ye = c * dx + s * dy, -s * dx + c * dy
        reach_a = self.half_along + self.agent_radius[:, None]
        reach_c = self.half_across + self.agent_radius[:, None]
        cand = sc.valid[:, sl] & (np.abs(xe) <= reach_a) & (np.abs(ye) <= reach_c)
        cand[sc.ego] = True  # the ego is always drawn (its pose is the camera's)
        ai, fi = np.nonzero(cand)
        is_ego = ai == sc.ego
        # ego last within each frame so it is never hidden by an overlapping box
        order = np.lexsort((is_ego, fi))
        ai, fi, is_ego = ai[order], fi[order], is_ego[order]
        sf = fi + sl.start  # scene frame of each pair
        gx = np.where(is_ego, 0.0, xe[ai, fi])
        gy = np.where(is_ego, 0.0, ye[ai, fi])
        gh = np.where(is_ego, 0.0, wrap_angle(sc.heading[ai, sf] - eh[fi]))
        length = sc.length[ai, sf].astype(np.float64)
        width = sc.width[ai, sf].astype(np.float64)
        hold = is_ego & ~sc.valid[sc.ego, sf]  # interpolated ego frame: reuse a valid ego size
        if hold.any():
            valid_sizes = np.flatnonzero(sc.valid[sc.ego])
            near = valid_sizes[np.abs(valid_sizes[None, :] - sf[hold][:, None]).argmin(1)]
            length[hold], width[hold] = sc.length[sc.ego, near], sc.width[sc.ego, near]
        ch, sh = np.cos(gh), np.sin(gh)
        sx = np.array([1, 1, -1, -1])[None, :] * (length / 2)[:, None]
        sy = np.array([1, -1, -1, 1])[None, :] * (width / 2)[:, None]
        cx = gx[:, None] + sx * ch[:, None] - sy * sh[:, None]
        cy = gy[:, None] + sx * sh[:, None] + sy * ch[:, None]
        h, w = cfg.height, cfg.width
        col, row = w / 2 - cy * cfg.ppm_across, h / 2 - cx * cfg.ppm_along
        visible = _visible_fraction(col, row, w, h)
        keep = (visible > 0) | is_ego
        pc, pr = w / 2 - gy * cfg.ppm_across, h / 2 - gx * cfg.ppm_along
        return {
            "index": ai[keep], "frame": fi[keep], "is_ego": is_ego[keep],
            "x": gx[keep], "y": gy[keep], "heading": gh[keep], "length": length[keep], "width": width[keep],
            "px_col": pc[keep], "px_row": pr[keep],
            "px_angle": np.arctan2(ch * cfg.ppm_along, -sh * cfg.ppm_across)[keep],
            "px_length": (length * np.hypot(ch * cfg.ppm_along, sh * cfg.ppm_across))[keep],
            "px_width": (width * np.hypot(sh * cfg.ppm_along, ch * cfg.ppm_across))[keep],
            "visible": visible[keep],
            "col": col[keep], "row": row[keep],
        }

    def _lights(self, frames: np.ndarray) -> dict:
        """Every (frame, light) with a known state whose disc touches the frame."""
        cfg, sc = self.config, self.scene
        empty = {"index": np.zeros(0, int), "frame": np.zeros(0, int), "px_col": np.zeros(0), "px_row": np.zeros(0),
                 "state": np.zeros(0, np.int8)}
        if sc.num_lights == 0:
            return empty
        eh = self.ego_h[frames]
        c, s = np.cos(eh), np.sin(eh)
        dx = sc.lights_pos[:, 0:1] - self.ego_x[frames]
        dy = sc.lights_pos[:, 1:2] - self.ego_y[frames]
        xe, ye = c * dx + s * dy, -s * dx + c * dy
        r = cfg.light_diameter_m / 2
        state = sc.lights_state[:, frames]
        on = (state > 0) & (np.abs(xe) < self.half_along + r) & (np.abs(ye) < self.half_across + r)
        li, fi = np.nonzero(on)
        if not len(li):
            return empty
        order = np.argsort(fi, kind="stable")
        li, fi = li[order], fi[order]
        lx, ly = xe[li, fi], ye[li, fi]
        col, row = cfg.width / 2 - ly * cfg.ppm_across, cfg.height / 2 - lx * cfg.ppm_along
        return {"index": li, "frame": fi, "x": lx, "y": ly, "px_col": col, "px_row": row, "state": state[li, fi]}

    def _truth(self, agents: dict, lights: dict) -> dict[str, np.ndarray]:
        sc = self.scene
        f32 = np.float32
        truth = {
            "agent_frame": agents["frame"].astype(np.int32),
            "agent_id": sc.agent_ids[agents["index"]].astype(str),
            "agent_type": sc.agent_types[agents["index"]].astype(np.int8),
            "agent_is_ego": agents["is_ego"].astype(bool),
        }
        for key in ("x", "y", "heading", "length", "width", "px_col", "px_row", "px_angle", "px_length",
                    "px_width", "visible"):
            truth[f"agent_{key}"] = agents[key].astype(f32)
        n = len(lights["index"])
        truth["light_frame"] = lights["frame"].astype(np.int32)
        truth["light_index"] = lights["index"].astype(np.int32)
        for key in ("x", "y", "px_col", "px_row"):
            truth[f"light_{key}"] = lights[key].astype(f32) if n else np.zeros(0, f32)
        truth["light_state"] = lights["state"].astype(np.int8) if n else np.zeros(0, np.int8)
        return truth


def render_clip(scenario: Scenario, config: RasterConfig, start: int = 0, num_frames: int | None = None,
                seed: int = 0, **kwargs) -> Clip:
    """One clip from one scenario (``start``/``num_frames`` in frames at ``config.fps``)."""
    return SceneRenderer(scenario, config).render(start, num_frames, seed, **kwargs)


def _pack(lanes: list[np.ndarray]):
    """Polylines -> (concatenated float64 points, start and end index of each, [L,4] boxes)."""
    if not lanes:
        return np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, int), np.zeros((0, 4))
    points = np.concatenate(lanes).astype(np.float64)
    lengths = np.array([len(p) for p in lanes])
    ends = np.cumsum(lengths)
    starts = ends - lengths
    box = np.concatenate([np.minimum.reduceat(points, starts), np.maximum.reduceat(points, starts)], 1)
    return points, starts, ends, box


def _tile_frames(x: np.ndarray, y: np.ndarray, size: float) -> np.ndarray:
    """Frame indices where a new map tile starts (plus the end). A tile holds at most ``size`` metres of
    ego path, so its frames fit in a ``size`` square; a stopped ego needs a single tile."""
    path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    tile = np.floor(path / size).astype(np.int64)
    starts = np.flatnonzero(np.diff(tile, prepend=-1))
    return np.append(starts, len(x))


def _visible_fraction(col: np.ndarray, row: np.ndarray, w: int, h: int) -> np.ndarray:
    """Share of each quad's area ([K,4] corners in pixels) inside [0,w] x [0,h] (exact).

    Boxes fully inside are 1, boxes beyond one frame edge 0; the rest are clipped (vectorised
    Sutherland-Hodgman, each edge only on the boxes that cross it, at most 8 vertices survive) and
    measured with the shoelace formula.
    """
    inside = (col >= 0).all(1) & (col <= w).all(1) & (row >= 0).all(1) & (row <= h).all(1)
    outside = (col <= 0).all(1) | (col >= w).all(1) | (row <= 0).all(1) | (row >= h).all(1)
    out = inside.astype(np.float64)
    part = np.flatnonzero(~inside & ~outside)
    if not len(part):
        return out
    poly = np.zeros((len(part), 8, 2))
    poly[:, :4, 0], poly[:, :4, 1] = col[part], row[part]
    count = np.full(len(part), 4)
    full_area = _shoelace(poly, count)
    for axis, bound, sign in ((0, 0.0, 1.0), (0, float(w), -1.0), (1, 0.0, 1.0), (1, float(h), -1.0)):
        used = np.arange(8)[None, :] < count[:, None]
        rows = np.flatnonzero((used & (sign * (poly[..., axis] - bound) < 0)).any(1))
        if len(rows):
            poly[rows], count[rows] = _clip_half_plane(poly[rows], count[rows], axis, bound, sign)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(full_area > 0, _shoelace(poly, count) / full_area, 0.0)
    out[part] = np.clip(frac, 0.0, 1.0)
    return out


def _clip_half_plane(poly: np.ndarray, count: np.ndarray, axis: int, bound: float, sign: float):
    """Clip polygons ([K,8,2], first ``count`` rows used) to sign * (p[axis] - bound) >= 0."""
    k = len(poly)
    slot = np.arange(8)[None, :]
    used = slot < count[:, None]
    other = np.take_along_axis(poly, np.where(slot + 1 < count[:, None], slot + 1, 0)[..., None], 1)
    d_cur = sign * (poly[..., axis] - bound)
    d_nxt = sign * (other[..., axis] - bound)
    cur_in, nxt_in = d_cur >= 0, d_nxt >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cur_in != nxt_in, d_cur / (d_cur - d_nxt), 0.0)
    pts = np.stack([poly, poly + (other - poly) * t[..., None]], 2).reshape(k, 16, 2)
    keep = np.stack([used & cur_in, used & (cur_in != nxt_in)], 2).reshape(k, 16)
    out = np.zeros((k, 8, 2))
    r, c = np.nonzero(keep)
    out[r, (np.cumsum(keep, 1) - 1)[r, c]] = pts[r, c]  # compact kept vertices to the front
    return out, keep.sum(1)


def _shoelace(poly: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Area of polygons stored as the first ``count`` rows of ``poly`` [K, M, 2]."""
    slot = np.arange(poly.shape[1])[None, :]
    nxt = np.where(slot + 1 < count[:, None], slot + 1, 0)
    other = np.take_along_axis(poly, nxt[..., None], 1)
    cross = poly[..., 0] * other[..., 1] - other[..., 0] * poly[..., 1]
    return 0.5 * np.abs(np.where(slot < count[:, None], cross, 0.0).sum(1))


def _safe_key(text: str) -> str:
    """WebDataset keys must not contain dots (they start the extension) or slashes."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text)
