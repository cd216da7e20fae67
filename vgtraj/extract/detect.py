"""Per-frame object detection in BEV occupancy frames (the paper's colour-mask method, vectorised).

Steps for a whole clip at once (frames are stacked into one tall image with a white separator row
between frames, so masks, morphology and connected components never leak across frames):

1. Pixel classes: saturation/value from a max/min pass, HSV only for the saturated pixels. Signal
   pixels (hue within ``light_hue_tol_deg`` of the palette's red / yellow / green, read from
   ``meta["palette"]``; saturated and bright) -> one opened mask -> light discs, state = majority
   colour. A disc cut by the border is re-centred from its far edge (it is a disc of known size).
2. Every light pixel (and a one-pixel rim) is given back to the object the disc hides: the colour of
   an object whose visible pixels' convex hull covers it (else background), so a vehicle passing under
   a light is whole again before the agent pass.
3. Masks for the ego (dark) and for the other agents (saturated, not a signal hue, which keeps grey
   lanes and the white background out); morphological opening. Ego and agents share one labelling
   pass (a blob is dark or coloured by its pixels' majority; an agent touching the ego is split from
   it by colour, as in step 5).
4. Blobs -> centre, size and orientation from second moments of the pixel set in ego-frame metres
   (sub-pixel; the min-area rectangle is taken in the principal-axis frame, which equals
   ``cv2.minAreaRect`` for rectangles and is vectorised over all blobs), colour, area, rectangularity
   (area / principal-frame bounding box) and circularity (``A / (2*pi*(l1+l2))``: 1 for a disc, 0.95
   for a square, lower for elongated shapes).
5. Touching agents of different colours are split by colour: a blob whose colour spread is large is
   re-segmented by k-means on its pixels' colours. The renderer's ``meta["agent_colors"]`` is never
   read: generated clips have no such list, and real and generated clips must be extracted alike
   (otherwise the round trip would validate a detector the generated clips never get).
6. Categories: ``ego`` (dark blob at the image centre), ``agent``, ``light`` (with state) and ``unknown``
   (area outside the category's range, failed shape test, or not one flat colour). Blobs cut by the
   border get looser shape tests (``touches_border`` marks them); blobs below ``min_blob_px`` are
   noise, counted but not reported.

Pixels -> ego-frame metres follow the clip contract (``vgtraj.shards.clip``): x forward, y left.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from vgtraj.errors import InputError
from vgtraj.raster.config import DEFAULT_PALETTE

CATEGORIES = ("ego", "agent", "light", "unknown")
EGO, AGENT, LIGHT, UNKNOWN = range(4)
SIGNALS = ("red", "yellow", "green")  # index + 1 == LightState

# The paper's colours, used only for clips whose meta lacks a palette.
FALLBACK_PALETTE = DEFAULT_PALETTE


@dataclass
class DetectConfig:
    light_hue_tol_deg: float = 20.0  # agent colours stay >= 45 deg away from signal hues
    light_min_sat: float = 0.5  # fraction of the palette colour's own saturation / value
    light_min_val: float = 0.5
    agent_min_sat: int = 70  # 0..255; lanes and background are unsaturated
    dark_max_val: int = 70  # 0..255; the ego is black
    open_px: int = 2  # opening kernel (px); 2 keeps 0.5-m pedestrians at 5 px/m
    min_blob_px: int = 3  # smaller blobs are noise (counted, not reported)
    agent_area_m2: tuple[float, float] = (0.15, 60.0)
    ego_area_m2: tuple[float, float] = (1.5, 60.0)
    light_area_rel: tuple[float, float] = (0.6, 1.5)  # x the disc area pi*(d/2)^2
    light_diameter_m: float = 2.0  # meta["light_diameter_m"] wins when the clip has it
    min_rectangularity: float = 0.65
    min_rectangularity_loose: float = 0.5  # for boxes cut by the border (still convex) and small ones
    pixelated_px: int = 40  # below this a rotated box's staircase edges lower its rectangularity
    light_border_min_rel: float = 0.03  # a disc cut by the border: any flat piece of signal colour
    min_circularity: float = 0.8
    shape_test_min_px: int = 12  # below this, pixelisation decides the shape: tests are skipped
    ego_max_offset_m: float = 1.5
    split_color_std: float = 14.0  # RGB std (0..255) above which a blob holds several colours
    split_min_sep: float = 25.0  # k-means centres closer than this are one colour
    max_color_std: float = 24.0  # an agent is one flat colour (RGB std); noise blobs are not
    max_color_std_small: float = 12.0  # stricter for blobs too small for the shape test
    default_ppm: float = 5.0
    palette: dict = field(default_factory=dict)  # overrides meta["palette"] when given


def check_frames(frames, where: str = "<clip>") -> np.ndarray:
    """Coerce frames to uint8 [T,H,W,3]; a wrong shape is an InputError, a wrong dtype is converted."""
    arr = np.asarray(frames)
    if arr.ndim == 3 and arr.shape[-1] in (3, 4):
        arr = arr[None]
    if arr.ndim != 4 or arr.shape[-1] not in (3, 4) or min(arr.shape[1:3]) < 2:
        raise InputError(where, f"frames must be RGB [T,H,W,3], got shape {tuple(arr.shape)}")
    arr = arr[..., :3]  # drop an alpha channel
    if arr.dtype != np.uint8:
        if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number):
            raise InputError(where, f"frames must be numeric RGB, got dtype {arr.dtype}")
        arr = arr.astype(np.float64)
        if not np.isfinite(arr).all():
            raise InputError(where, "frames contain NaN or inf values")
        if arr.size and arr.max() <= 1.0:  # float images in [0, 1]
            arr = arr * 255.0
        arr = np.clip(np.rint(arr), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(arr)


@dataclass
class Geometry:
    height: int
    width: int
    ppm_along: float
    ppm_across: float

    def to_metres(self, row_px, col_px):
        """Continuous image coordinates -> ego-frame (x forward, y left) metres."""
        return (self.height / 2 - row_px) / self.ppm_along, (self.width / 2 - col_px) / self.ppm_across


def geometry(meta: dict, frames: np.ndarray, config: DetectConfig) -> Geometry:
    ppm = float(meta.get("ppm", config.default_ppm))
    return Geometry(int(frames.shape[1]), int(frames.shape[2]),
                    float(meta.get("ppm_along", ppm)), float(meta.get("ppm_across", ppm)))


def palette_of(meta: dict, config: DetectConfig) -> dict:
    pal = {k: list(v) for k, v in FALLBACK_PALETTE.items()}
    pal.update(meta.get("palette") or {})
    pal.update(config.palette or {})
    return pal


# pixel classes (one uint8 label per pixel before segmentation)
C_NONE, C_RED, C_YELLOW, C_GREEN, C_AGENT, C_DARK = range(6)


def _palette_hsv(palette: dict) -> np.ndarray:
    rgb = np.uint8([[palette[name] for name in SIGNALS]])
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0].astype(np.int16)  # [3, (h 0..179, s, v)]


def _classify(rgb: np.ndarray, sig_hsv: np.ndarray, config: DetectConfig) -> np.ndarray:
    """Pixel classes for an [..., 3] RGB array. HSV is computed only for the saturated pixels.

    Background, lanes and ego are unsaturated, so a numpy max/min pass settles most pixels and the
    (slow) colour conversion runs on the few coloured ones.
    """
    flat = rgb.reshape(-1, 3)
    r, g, b = cv2.split(np.ascontiguousarray(rgb.reshape(-1, rgb.shape[-2], 3)))
    mx = cv2.max(cv2.max(r, g), b).ravel()
    chroma = cv2.subtract(mx, cv2.min(cv2.min(r, g), b).ravel()).ravel()
    dark = mx <= config.dark_max_val
    cls = dark.view(np.uint8) * np.uint8(C_DARK)
    # saturation (max-min)/max >= agent_min_sat/255, in integers, for non-dark pixels
    thr = cv2.multiply(mx, config.agent_min_sat / 255.0, dtype=cv2.CV_8U).ravel()
    idx = np.flatnonzero((chroma >= thr) & ~dark & (chroma > 0))
    if idx.size:
        hsv = cv2.cvtColor(flat[idx][:, None, :], cv2.COLOR_RGB2HSV)[:, 0].astype(np.int16)
        out = np.full(idx.size, C_AGENT, np.uint8)
        for k in range(3):
            h, s, v = sig_hsv[k]
            dh = np.abs(hsv[:, 0] - h)
            dh = np.minimum(dh, 180 - dh)
            hit = ((dh <= config.light_hue_tol_deg / 2) & (hsv[:, 1] >= config.light_min_sat * s)
                   & (hsv[:, 2] >= config.light_min_val * v))
            out[hit] = C_RED + k
        cls[idx] = out
    return cls.reshape(rgb.shape[:-1])


def agent_colour_patches(frames, meta: dict | None = None, config: DetectConfig | None = None,
                         where: str = "<clip>") -> tuple[np.ndarray, np.ndarray]:
    """(pixel count, RGB standard deviation) of every connected patch of agent-coloured pixels (8-connected,
    frame by frame, at least ``min_blob_px``), before the opening and the colour split of ``detect_clip``.

    A real agent is one such patch of one flat colour (spread 0). A soft smudge of the agent band is a patch
    of the same size whose colour varies; ``detect_clip`` splits it by colour into specks, so its agents
    alone cannot say whether a generator paints nothing there or a car-sized blob that is not yet flat."""
    config = config or DetectConfig()
    meta = meta or {}
    frames = check_frames(frames, where)
    tall = _tall_image(frames)
    mask = (_classify(tall, _palette_hsv(palette_of(meta, config)), config) == C_AGENT).view(np.uint8)
    _, labels = cv2.connectedComponents(mask, connectivity=8)
    st = _blob_stats(labels, frames.shape[1] + 1, geometry(meta, frames, config), tall, np.flatnonzero(mask))
    keep = st["cnt"] >= config.min_blob_px
    return st["cnt"][keep].astype(np.int64), st["color_std"][keep]


def _tall_image(frames: np.ndarray) -> np.ndarray:
    """Frames [T,H,W,3] stacked into one [T*(H+1),W,3] image with a white row after each, so masks,
    morphology and connected components never leak from one frame into the next."""
    t, h, w, _ = frames.shape
    tall = np.full((t, h + 1, w, 3), 255, np.uint8)
    tall[:, :h] = frames
    return tall.reshape(t * (h + 1), w, 3)


def _open(mask: np.ndarray, px: int) -> np.ndarray:
    """Opening with a px-square kernel; anchors chosen so even kernels do not shift the mask.

    (``cv2.morphologyEx`` uses one anchor for both steps, which moves a 2x2 opening by a pixel.)
    The left and right edges are extended by replication first: an object cut by a side edge down to a
    strip narrower than the kernel continues outside the frame, so it is kept (the tall image's frames
    are separated by white rows, so top and bottom edges are not extended).
    """
    m = mask.astype(np.uint8)
    if px > 1:
        pad = px - 1
        m = cv2.copyMakeBorder(m, 0, 0, pad, pad, cv2.BORDER_REPLICATE)
        k = np.ones((px, px), np.uint8)
        m = cv2.dilate(cv2.erode(m, k, anchor=(0, 0)), k, anchor=(px - 1, px - 1))[:, pad:-pad]
    return np.ascontiguousarray(m)


def _fill_lights(rgb, cls, boxes, hp: int, h: int, config) -> tuple[np.ndarray, np.ndarray]:
    """Give the pixels under each light disc (+1-px rim) back to the objects the disc hides.

    For each object colour seen around a disc (the ego's black, each agent colour), the hidden pixels
    inside the convex hull of that colour's visible pixels take it: a vehicle passing under a disc is
    one box again rather than two halves. Hidden pixels outside every hull become background (what
    lies there cannot be known; a hidden vehicle end is restored later from its track, see
    ``track.complete_occluded``). ``boxes`` are the light blobs' (r0, r1, c0, c1). Returns the filled
    image and its pixel classes, with no light class left.
    """
    out, out_cls = rgb.copy(), cls.copy()
    kernel = np.ones((3, 3), np.uint8)
    margin = 4
    frame_top = (boxes[0] // hp) * hp
    top, bottom = np.maximum(boxes[0] - margin, frame_top), np.minimum(boxes[1] + margin, frame_top + h)
    left, right = np.maximum(boxes[2] - margin, 0), np.minimum(boxes[3] + margin, rgb.shape[1])
    # only lights with an agent or the ego around them have anything to give back
    objects = cv2.integral(((cls == C_AGENT) | (cls == C_DARK)).view(np.uint8))
    near = objects[bottom, right] - objects[top, right] - objects[bottom, left] + objects[top, left] > 0
    for r0, r1, c0, c1 in zip(top[near], bottom[near], left[near], right[near]):
        crop, crop_cls = out[r0:r1, c0:c1], out_cls[r0:r1, c0:c1]
        hidden = cv2.dilate(((crop_cls >= C_RED) & (crop_cls <= C_GREEN)).view(np.uint8), kernel).view(bool)
        seen = ((crop_cls == C_AGENT) | (crop_cls == C_DARK)) & ~hidden
        packed = (crop[..., 0].astype(np.int32) << 16) | (crop[..., 1].astype(np.int32) << 8) | crop[..., 2]
        colours, first = np.unique(packed[seen], return_index=True)
        kinds = crop_cls[seen][first]
        crop_cls[hidden] = C_NONE
        for colour, kind in zip(colours, kinds):
            pts = np.argwhere(seen & (packed == colour))
            if len(pts) < 3:
                continue
            hull = np.zeros(hidden.shape, np.uint8)
            cv2.fillConvexPoly(hull, cv2.convexHull(pts[:, ::-1].astype(np.int32)), 1)
            inside = hidden & hull.view(bool)
            crop[inside] = ((colour >> 16) & 255, (colour >> 8) & 255, colour & 255)
            crop_cls[inside] = kind
    out_cls[(out_cls >= C_RED) & (out_cls <= C_GREEN)] = C_NONE
    return out, out_cls


def _blob_stats(labels: np.ndarray, hp: int, geo: Geometry, rgb: np.ndarray, idx: np.ndarray) -> dict:
    """Per-blob moments, bounding box, principal-axis extents and colour, for every label present.

    Pixels are grouped by label with one stable (radix) sort, then summed with ``reduceat``: a handful
    of passes over the labelled pixels ``idx``, however many blobs there are. Moments are taken in
    pixel units and scaled to ego-frame metres (x = (H/2 - row)/ppm_along, y = (W/2 - col)/ppm_across).
    """
    w = labels.shape[1]
    lab = labels.ravel()[idx]  # idx: the labelled pixels (flat indices), found once per mask
    if not lab.size:
        empty = {k: np.zeros(0) for k in ("cnt", "x", "y", "theta", "l1", "l2", "ext_u", "ext_v", "color_std")}
        return empty | {"label": np.zeros(0, np.intp), "frame": np.zeros(0, np.intp), "border": np.zeros(0, bool),
                        "color": np.zeros((0, 3)), "bbox": (np.zeros(0, int),) * 4}
    order = np.argsort(lab.astype(np.uint16) if lab.max() < 65536 else lab, kind="stable")
    idx, lab = idx[order], lab[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    cnt = np.diff(np.r_[starts, lab.size]).astype(np.float64)
    row, col = np.divmod(idx, w)
    fr, fc = (row % hp).astype(np.float64) + 0.5, col.astype(np.float64) + 0.5  # pixel centres

    def mean(v):
        return np.add.reduceat(v, starts) / cnt

    mr, mc = mean(fr), mean(fc)
    pa, pc = geo.ppm_along, geo.ppm_across
    sxx = (mean(fr * fr) - mr * mr) / pa**2
    syy = (mean(fc * fc) - mc * mc) / pc**2
    sxy = (mean(fr * fc) - mr * mc) / (pa * pc)
    pix = rgb.reshape(-1, 3)[idx].astype(np.float64)
    color = np.stack([mean(pix[:, k]) for k in range(3)], axis=1)
    color_var = sum(mean(pix[:, k] ** 2) - color[:, k] ** 2 for k in range(3))
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    rep = np.repeat(np.arange(len(starts)), cnt.astype(np.int64))
    a, b = np.cos(theta)[rep] / pa, np.sin(theta)[rep] / pc  # u = -(row a + col b) + const, v alike

    def extent(q):
        return np.maximum.reduceat(q, starts) - np.minimum.reduceat(q, starts)

    half = np.sqrt(np.maximum((sxx - syy) ** 2 / 4 + sxy**2, 0))
    tr = sxx + syy
    r0, r1 = np.minimum.reduceat(row, starts), np.maximum.reduceat(row, starts)
    c0, c1 = np.minimum.reduceat(col, starts), np.maximum.reduceat(col, starts)
    x, y = geo.to_metres(mr, mc)
    return dict(label=lab[starts], cnt=cnt, x=x, y=y, theta=theta, l1=tr / 2 + half,
                l2=np.maximum(tr / 2 - half, 0), ext_u=extent(fr * a + fc * b),
                ext_v=extent(fc * np.cos(theta)[rep] / pc - fr * np.sin(theta)[rep] / pa), color=color,
                color_std=np.sqrt(np.maximum(color_var, 0) / 3), frame=r0 // hp,
                border=((r0 % hp) == 0) | ((r1 % hp) == geo.height - 1) | (c0 == 0) | (c1 == w - 1),
                bbox=(r0, r1 + 1, c0, c1 + 1))


def _colour_clusters(pix: np.ndarray, seed: int, config: DetectConfig, max_k: int = 4):
    """k-means labels for a blob's colours with the fewest clusters (2..max_k) that are each flat.

    None when the best split's centres are closer than ``split_min_sep`` (one shaded object, not two).
    """
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    last = None
    for k in range(2, min(max_k, len(pix)) + 1):
        cv2.setRNGSeed(seed)  # k-means++ seeding: same clip, same split
        _, assign, centres = cv2.kmeans(pix, k, None, crit, 2, cv2.KMEANS_PP_CENTERS)
        assign = assign.ravel()
        gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)[np.triu_indices(k, 1)]
        if gaps.min() < config.split_min_sep:
            return last
        spread = max(np.sqrt(pix[assign == c].var(0).mean()) for c in range(k) if (assign == c).any())
        last = assign
        if spread <= config.split_color_std:
            break
    return last


def _split_by_color(labels, n, stats, rgb, config) -> bool:
    """Re-segment multi-coloured agent blobs in place (new labels from ``n`` up); True if any split."""
    mixed = np.flatnonzero((stats["color_std"] > config.split_color_std) & (stats["cnt"] >= 2 * config.min_blob_px))
    split = False
    r0, r1, c0, c1 = stats["bbox"]
    for i in mixed:
        lab = stats["label"][i]
        sub = labels[r0[i]:r1[i], c0[i]:c1[i]]
        region = sub == lab
        pix = rgb[r0[i]:r1[i], c0[i]:c1[i]][region].astype(np.float32)
        assign = _colour_clusters(pix, int(lab), config)
        if assign is None:
            continue
        groups = np.unique(assign)
        for g in groups[1:]:  # the first colour keeps the old label
            part = np.zeros(region.shape, np.uint8)
            part[region] = assign == g
            k, comp = cv2.connectedComponents(part, connectivity=8)
            for j in range(1, k):
                sub[comp == j] = n
                n += 1
                split = True
    return split


def _centre_cut_discs(st: dict, lights: np.ndarray, hp: int, geo: Geometry, config: DetectConfig) -> None:
    """Centres of light discs cut by the border, in place, from the edge opposite the cut.

    A cut disc's visible centroid slides as it enters, which would read as a slower ego; its far edge
    sits one radius from the true centre (the rasterizer draws discs with an isotropic pixel radius).
    """
    r0, r1, c0, c1 = st["bbox"]
    top, bottom = r0 % hp == 0, (r1 - 1) % hp == geo.height - 1
    left, right = c0 == 0, c1 == geo.width
    radius = config.light_diameter_m / 2 * min(geo.ppm_along, geo.ppm_across)
    rows = np.where(top & ~bottom, (r1 - 1) % hp + 1 - radius, np.where(bottom & ~top, r0 % hp + radius, np.nan))
    cols = np.where(left & ~right, c1 - radius, np.where(right & ~left, c0 + radius, np.nan))
    x, y = geo.to_metres(rows, cols)
    fix_x, fix_y = lights & np.isfinite(x), lights & np.isfinite(y)
    st["x"] = np.where(fix_x, x, st["x"])
    st["y"] = np.where(fix_y, y, st["y"])


def _cut_anchors(st: dict, hp: int, geo: Geometry):
    """Which frame edges a blob touches (bits: 1 top, 2 bottom, 4 left, 8 right) and a point that moves
    with the object while it stays cut the same way.

    The visible part's centroid of a box entering the frame moves at half the box's speed; its edge
    away from the cut moves with the box. So along a cut axis the anchor is that far edge (cut on one
    side only; cut on both, nothing along that axis moves with the object and the centroid is kept).
    """
    r0, r1, c0, c1 = st["bbox"]  # exclusive ends, rows in the tall image
    top, bottom = r0 % hp == 0, (r1 - 1) % hp == geo.height - 1
    left, right = c0 == 0, c1 == geo.width
    cut = (top * 1 + bottom * 2 + left * 4 + right * 8).astype(np.int8)
    row = np.where(top & ~bottom, (r1 - 1) % hp + 1, np.where(bottom & ~top, r0 % hp, np.nan))
    col = np.where(left & ~right, c1, np.where(right & ~left, c0, np.nan))
    ax, ay = geo.to_metres(row, col)
    return cut, np.where(np.isfinite(ax), ax, st["x"]), np.where(np.isfinite(ay), ay, st["y"])


def detect_clip(frames, meta: dict | None = None, config: DetectConfig | None = None, where: str = "<clip>") -> dict:
    """All objects in every frame of a clip -> dict of equal-length columns (one row per object).

    Columns: frame, category (index into CATEGORIES), x, y, heading (rad, ego frame, mod pi), length,
    width, area (m^2), color (uint8 [n,3] RGB as drawn), rectangularity, circularity, touches_border,
    occluded (an agent or ego blob touching a light disc, so partly hidden or reconstructed),
    light_state (LightState, 0 for non-lights), cut_sides and anchor_x/anchor_y (see ``_cut_anchors``); plus ``noise_blobs`` (blobs too small to report, a count)
    and ``num_frames``.
    """
    config = config or DetectConfig()
    meta = meta or {}
    if meta.get("light_diameter_m"):  # a preset with other discs than the paper's 2 m
        config = replace(config, light_diameter_m=float(meta["light_diameter_m"]))
    frames = check_frames(frames, where)
    t, h, w, _ = frames.shape
    if (int(meta.get("height", h)), int(meta.get("width", w))) != (h, w):
        raise InputError(where, f"frames are {h}x{w} but meta says {meta['height']}x{meta['width']}")
    geo = geometry(meta, frames, config)
    pal = palette_of(meta, config)
    hp = h + 1  # one white separator row per frame
    tall = _tall_image(frames)
    sig_hsv = _palette_hsv(pal)
    cls = _classify(tall, sig_hsv, config)

    # Lights first (one opened mask of all signal colours; a blob's state is its majority colour),
    # then the agent pass on the image with the lights filled in.
    passes = []
    light = (cls >= C_RED) & (cls <= C_GREEN)
    filled, fcls = tall, cls
    if light.any():
        mask = _open(light, config.open_px)
        n, lab = cv2.connectedComponents(mask, connectivity=8)
        idx = np.flatnonzero(mask)
        st = _blob_stats(lab, hp, geo, tall, idx)
        votes = np.bincount(lab.ravel()[idx] * 4 + cls.ravel()[idx], minlength=4 * n).reshape(n, 4)
        st["state"] = votes[st["label"], 1:].argmax(1) + 1
        passes.append(("light", st))
        filled, fcls = _fill_lights(tall, cls, st["bbox"], hp, h, config)
        near_light = np.flatnonzero(cv2.dilate(light.view(np.uint8), np.ones((3, 3), np.uint8)))
    else:
        near_light = np.zeros(0, np.int64)
    # The ego and the agents share one pass: touching ones differ in colour and are split like two
    # touching agents; each blob is then dark (ego candidate) or coloured by its pixels' majority.
    mask = _open((fcls == C_DARK) | (fcls == C_AGENT), config.open_px)
    n, lab = cv2.connectedComponents(mask, connectivity=8)
    if n > 1:
        passes.append(("objects", (lab, n, np.flatnonzero(mask))))

    px_area = 1.0 / (geo.ppm_along * geo.ppm_across)
    disc = np.pi * (config.light_diameter_m / 2) ** 2
    out = {k: [] for k in ("frame", "category", "x", "y", "heading", "length", "width", "area", "color",
                           "rectangularity", "circularity", "touches_border", "occluded", "light_state",
                           "cut_sides", "anchor_x", "anchor_y")}
    noise = 0
    for kind, st in passes:
        if kind != "light":
            lab, n, idx = st
            st = _blob_stats(lab, hp, geo, filled, idx)
            if _split_by_color(lab, n, st, filled, config):
                st = _blob_stats(lab, hp, geo, filled, idx)
            size = int(lab.max()) + 1
            touched = np.zeros(size, bool)
            touched[lab.ravel()[near_light]] = True
            st["occluded"] = touched[st["label"]]
            labels = lab.ravel()[idx]
            dark = np.bincount(labels, weights=fcls.ravel()[idx] == C_DARK, minlength=size)
            st["dark"] = dark[st["label"]] * 2 > st["cnt"]
        else:
            st["occluded"] = np.zeros(st["label"].size, bool)
        keep = st["cnt"] >= config.min_blob_px
        noise += int(np.count_nonzero(~keep))
        if not keep.any():
            continue
        st = {k: (tuple(b[keep] for b in v) if k == "bbox" else v[keep]) for k, v in st.items()}
        frame, border, cnt = st["frame"], st["border"], st["cnt"]
        area = cnt * px_area
        l1, l2 = st["l1"], st["l2"]
        aspect = np.sqrt((12 * l1 + px_area) / (12 * l2 + px_area))
        length, width = np.sqrt(area * aspect), np.sqrt(area / aspect)
        pix = np.sqrt(px_area)
        rect = area / ((st["ext_u"] + pix) * (st["ext_v"] + pix))
        circ = area / (2 * np.pi * np.maximum(l1 + l2 + px_area / 6, 1e-9))
        small = cnt < config.shape_test_min_px
        if kind == "light":
            lo, hi = config.light_area_rel[0] * disc, config.light_area_rel[1] * disc
            ok = (area <= hi) & (st["color_std"] <= config.max_color_std) & np.where(
                border, area >= config.light_border_min_rel * disc,
                (area >= lo) & (small | (circ >= config.min_circularity)))
            cat = np.where(ok, LIGHT, UNKNOWN)
            _centre_cut_discs(st, cat == LIGHT, hp, geo, config)
        else:
            lo, hi = config.agent_area_m2
            loose = border | (cnt < config.pixelated_px)  # cut boxes, and small boxes where pixels show
            shape = small | (rect >= np.where(loose, config.min_rectangularity_loose, config.min_rectangularity))
            flat = st["color_std"] <= np.where(small, config.max_color_std_small, config.max_color_std)
            cat = np.where(~st["dark"] & (area <= hi) & (area >= lo) & shape & flat, AGENT, UNKNOWN)
            dist = np.hypot(st["x"], st["y"])
            cand = st["dark"] & (dist <= config.ego_max_offset_m) & (area >= config.ego_area_m2[0]) & (
                area <= config.ego_area_m2[1])
            sel = np.flatnonzero(cand)
            sel = sel[np.lexsort((dist[sel], frame[sel]))]  # one ego per frame: the candidate nearest the centre
            cat[sel[np.r_[True, frame[sel][1:] != frame[sel][:-1]]] if sel.size else sel] = EGO
        out["frame"].append(frame)
        out["category"].append(cat)
        out["x"].append(st["x"])
        out["y"].append(st["y"])
        out["heading"].append(st["theta"])
        out["length"].append(length)
        out["width"].append(width)
        out["area"].append(area)
        out["color"].append(np.clip(np.rint(st["color"]), 0, 255))
        out["rectangularity"].append(np.minimum(rect, 1.0))
        out["circularity"].append(np.minimum(circ, 1.0))
        out["touches_border"].append(border)
        out["occluded"].append(st["occluded"])
        cut, ax, ay = _cut_anchors(st, hp, geo)
        lit = cat == LIGHT  # cut discs were re-centred above: their centre is whole
        out["cut_sides"].append(np.where(lit, 0, cut))
        out["anchor_x"].append(np.where(lit, st["x"], ax))
        out["anchor_y"].append(np.where(lit, st["y"], ay))
        out["light_state"].append(np.where(cat == LIGHT, st["state"], 0) if kind == "light" else np.zeros(cat.size))
    dtypes = dict(frame=np.int32, category=np.int8, color=np.uint8, touches_border=bool, occluded=bool, cut_sides=np.int8,
                  light_state=np.int8)
    cols_out = {}
    for k, parts in out.items():
        dt = dtypes.get(k, np.float32)
        cols_out[k] = (np.concatenate(parts).astype(dt) if parts
                       else np.zeros((0, 3) if k == "color" else 0, dt))
    order = np.argsort(cols_out["frame"], kind="stable")
    result = {k: v[order] for k, v in cols_out.items()}
    result["noise_blobs"] = noise
    result["num_frames"] = t
    return result
