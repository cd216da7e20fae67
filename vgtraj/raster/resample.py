"""Bring a Scenario onto the raster's frame rate, and fill ego gaps so the camera always has a pose.

Linear interpolation for positions and sizes, shortest-arc interpolation for headings, nearest frame
for light states; an interpolated state is valid only if both neighbours are.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vgtraj.errors import VgtrajError
from vgtraj.scenario import Scenario


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def resample(scenario: Scenario, fps: float) -> Scenario:
    """Return ``scenario`` at ``1/fps`` seconds per frame (itself when it already is, to within 0.1 %:
    timestamps read from files are rarely exact, e.g. dt = 0.09999 s)."""
    if abs(scenario.dt * fps - 1.0) < 1e-3:
        return scenario
    n_new = int(np.floor((scenario.num_frames - 1) * scenario.dt * fps + 1e-6)) + 1
    if n_new < 1:
        raise VgtrajError(f"scenario {scenario.id}: too short to resample to {fps} fps")
    pos = np.arange(n_new) / fps / scenario.dt  # fractional source frame of each new frame
    i0 = np.minimum(np.floor(pos).astype(int), scenario.num_frames - 1)
    i1 = np.minimum(i0 + 1, scenario.num_frames - 1)
    a = (pos - i0).astype(np.float32)
    exact = a < 1e-6

    def lerp(v):
        return v[:, i0] * (1 - a) + v[:, i1] * a

    heading = scenario.heading[:, i0] + wrap_angle(scenario.heading[:, i1] - scenario.heading[:, i0]) * a
    valid = scenario.valid[:, i0] & (scenario.valid[:, i1] | exact)
    nearest = np.minimum(np.rint(pos).astype(int), scenario.num_frames - 1)
    out = dataclasses.replace(
        scenario,
        dt=1.0 / fps,
        x=lerp(scenario.x), y=lerp(scenario.y), heading=wrap_angle(heading).astype(np.float32),
        length=lerp(scenario.length), width=lerp(scenario.width), valid=valid,
        lights_state=None if scenario.lights_state is None else scenario.lights_state[:, nearest],
        lights_raw=None if scenario.lights_raw is None else scenario.lights_raw[:, nearest],
        meta={**scenario.meta, "resampled_from_dt": scenario.dt},
    )
    for name in ("x", "y", "length", "width"):
        setattr(out, name, np.where(valid, getattr(out, name), 0).astype(np.float32))
    return out


def ego_track(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ego (x, y, heading, valid) for every frame; gaps interpolated, ends held (the camera needs a pose)."""
    e = scenario.ego
    valid = scenario.valid[e]
    t = np.arange(scenario.num_frames)
    tv = t[valid]
    x = np.interp(t, tv, scenario.x[e, valid].astype(np.float64))
    y = np.interp(t, tv, scenario.y[e, valid].astype(np.float64))
    h = np.interp(t, tv, np.unwrap(scenario.heading[e, valid].astype(np.float64)))
    return x, y, h, valid
