"""Relative dynamics per track, and the ego's own speed from the lights it passes.

Smoothing: a Savitzky-Golay filter (``scipy.signal.savgol_filter``, local quadratic, evaluated as its
first and second derivative). Why: detected centres carry sub-pixel quantisation noise (~0.05 m at
5 px/m) that plain finite differences amplify to ~1 m/s and ~10 m/s^2 at 10 Hz; a local quadratic
averages it away yet reproduces constant-velocity and constant-acceleration motion exactly (no lag,
no bias), and it handles the track ends by fitting the edge window. Gaps (missed frames bridged by the
tracker) are filled by linear interpolation before filtering so the time base stays uniform.
Velocity uses a ~0.7-s window, acceleration a longer ~1.5-s one (second derivatives are noisier).

Ego speed: the ego sits at the image centre, so its motion is invisible directly. Lights are fixed in
the world, so for a light at ego-frame p = (x, y) with the ego moving forward at v and turning at w:
``dx/dt = -v + w*y`` and ``dy/dt = -w*x``. All lights seen in a frame give a least-squares (v, w)
(a small ridge on w keeps a single light straight ahead well-posed).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_coeffs


@dataclass
class DynamicsConfig:
    velocity_window_s: float = 0.7
    accel_window_s: float = 1.5
    polyorder: int = 2
    yaw_ridge: float = 1.0  # m^2; regularises w when lights sit near the ego's axis


def _odd_window(seconds: float, fps: float, length: int) -> int:
    w = max(3, int(round(seconds * fps)) | 1)
    if w > length:
        w = length if length % 2 else length - 1
    return w


@lru_cache(maxsize=256)
def _sg_weights(window: int, order: int, deriv: int) -> np.ndarray:
    """Savitzky-Golay derivative weights (unit spacing): every position of one window, [window, window].

    Row ``half`` is the centred filter; rows before/after it evaluate the polynomial fitted to an edge
    window at the track's first/last samples (scipy's ``mode="interp"``, without its per-call fits).
    """
    return np.stack([savgol_coeffs(window, order, deriv=deriv, pos=p, use="dot") for p in range(window)])


def _derivatives(values: np.ndarray, dt: float, win_v: int, win_a: int, order: int):
    """First and second derivative of a uniformly sampled series (NaN when too short)."""
    n = len(values)
    vel = np.full(n, np.nan)
    acc = np.full(n, np.nan)
    if n == 2:
        vel[:] = (values[1] - values[0]) / dt
    elif n >= 3:
        vel = _apply(values, win_v, min(order, win_v - 1), 1) / dt
        acc = _apply(values, win_a, min(order, win_a - 1), 2) / dt**2
    return vel, acc


def _apply(values: np.ndarray, window: int, order: int, deriv: int) -> np.ndarray:
    if deriv > order:
        return np.zeros(len(values))
    w = _sg_weights(window, order, deriv)
    half = window // 2
    out = np.empty(len(values))
    out[half:len(values) - half] = np.convolve(values, w[half][::-1], mode="valid")
    out[:half] = w[:half] @ values[:window]
    out[len(values) - half:] = w[half + 1:] @ values[-window:]
    return out


def relative_dynamics(frame, track_id, x, y, dt: float, config: DynamicsConfig | None = None,
                      reliable=None) -> dict:
    """Per row: rel_vx, rel_vy, rel_ax, rel_ay, rel_speed, rel_accel (d|v|/dt, signed).

    Rows are grouped by ``track_id``; each track's frames may have gaps (filled by interpolation).
    ``reliable`` (bool per row, optional) marks rows whose centre is trustworthy: a box cut by the frame
    border has its visible part's centre, which slides as the box enters or leaves. Where a track has
    at least 3 reliable rows, its dynamics are fitted on those alone (the rest count as gaps) and
    rows outside their span keep the estimate from all rows.
    """
    cfg = config or DynamicsConfig()
    frame = np.asarray(frame, np.int64)
    n = len(frame)
    out = {k: np.full(n, np.nan) for k in ("rel_vx", "rel_vy", "rel_ax", "rel_ay", "rel_speed", "rel_accel")}
    if not n:
        return out
    order = np.lexsort((frame, track_id))
    tid = np.asarray(track_id)[order]
    cuts = np.flatnonzero(np.diff(tid)) + 1
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    good = np.ones(n, bool) if reliable is None else np.asarray(reliable, bool)
    for rows in np.split(order, cuts):
        if len(rows) > 1 and (np.diff(frame[rows]) == 0).any():  # duplicate frames: keep the first
            rows = rows[np.concatenate([[True], np.diff(frame[rows]) > 0])]
        _fit(rows, rows, frame, x, y, dt, cfg, out)
        sure = rows[good[rows]]
        if len(sure) >= 3 and len(sure) < len(rows):
            span = rows[(frame[rows] >= frame[sure[0]]) & (frame[rows] <= frame[sure[-1]])]
            _fit(sure, span, frame, x, y, dt, cfg, out)
    speed = np.hypot(out["rel_vx"], out["rel_vy"])
    with np.errstate(invalid="ignore", divide="ignore"):
        tangential = (out["rel_vx"] * out["rel_ax"] + out["rel_vy"] * out["rel_ay"]) / speed
    out["rel_speed"] = speed
    out["rel_accel"] = np.where(speed > 1e-6, tangential, np.hypot(out["rel_ax"], out["rel_ay"]))
    return out


def _fit(rows, targets, frame, x, y, dt, cfg, out) -> None:
    """Fit on ``rows`` (frame-sorted, one track), write derivatives at ``targets`` (within their span)."""
    f = frame[rows]
    span = f[-1] - f[0] + 1
    fps = 1.0 / dt
    win_v = _odd_window(cfg.velocity_window_s, fps, span)
    win_a = _odd_window(cfg.accel_window_s, fps, span)
    idx = frame[targets] - f[0]
    for coord, vk, ak in ((x, "rel_vx", "rel_ax"), (y, "rel_vy", "rel_ay")):
        series = coord[rows] if span == len(rows) else np.interp(np.arange(f[0], f[-1] + 1), f, coord[rows])
        vel, acc = _derivatives(series, dt, win_v, win_a, cfg.polyorder)
        out[vk][targets] = vel[idx]
        out[ak][targets] = acc[idx]


def ego_motion_from_lights(frame, x, y, vx, vy, num_frames: int, config: DynamicsConfig | None = None):
    """Per frame (v forward m/s, w yaw rate rad/s) from static lights' relative motion; NaN without lights."""
    cfg = config or DynamicsConfig()
    ok = np.isfinite(vx) & np.isfinite(vy)
    f, x, y, vx, vy = (np.asarray(a)[ok] for a in (frame, x, y, vx, vy))

    def s(w):
        return np.bincount(f, weights=w, minlength=num_frames)[:num_frames]

    cnt = s(np.ones(len(f)))
    a11, a12, a22 = cnt, -s(y), s(x * x + y * y) + cfg.yaw_ridge
    b1, b2 = -s(vx), s(y * vx - x * vy)
    det = a11 * a22 - a12 * a12
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(cnt > 0, (a22 * b1 - a12 * b2) / det, np.nan)
        w = np.where(cnt > 0, (a11 * b2 - a12 * b1) / det, np.nan)
    return v, w
