"""The extraction's output format: two Parquet tables per clip, written atomically.

``<DIR>/<clip>.tracks.parquet`` — one row per detected object per frame:

=============== ======== ===============================================================
clip            string   clip key
frame           int32    frame index within the clip
t               float32  seconds since the clip's first frame (frame / fps)
track_id        int32    persistent within the clip; 0 is the ego
category        string   ego | agent | light | unknown
x, y            float32  centre in the ego frame (m; x forward, y left)
heading         float32  box orientation in the ego frame (rad, CCW from x; mod pi, in (-pi/2, pi/2])
length, width   float32  box size (m), length >= width
area            float32  pixel area (m^2)
color_r/g/b     uint8    mean RGB of the blob as drawn
rectangularity  float32  area / principal-axis bounding box (1 for a rectangle)
circularity     float32  area / (2 pi (l1 + l2)) from second moments (1 for a disc)
touches_border  bool     blob reaches the frame edge (its box may be cut)
occluded        bool     blob touches a light disc (hidden part reconstructed, see detect/track)
rel_vx, rel_vy  float32  velocity relative to the ego, ego frame (m/s); NaN for single-frame tracks
rel_ax, rel_ay  float32  acceleration relative to the ego (m/s^2); NaN for tracks under 3 frames
rel_speed       float32  |rel_v| (m/s)
rel_accel       float32  d|rel_v|/dt (m/s^2, signed)
=============== ======== ===============================================================

``<DIR>/<clip>.lights.parquet`` — one row per detected light per frame: ``clip``, ``frame``, ``t``,
``track_id``, ``x``, ``y`` (as above), ``state`` int8 (LightState: 0 unknown, 1 red, 2 yellow,
3 green), ``ego_speed`` float32 (m/s, estimated from the motion of every light in that frame; NaN when
no light in the frame has a velocity yet) and ``ego_yaw_rate`` float32 (rad/s, same estimate).

Both files carry the clip's key and frame count in their Parquet key-value metadata (``vgtraj.clip``,
``vgtraj.num_frames``), so a clip with no detection at all (a blank generated clip) still counts with
every one of its frames (``read_frame_counts``).

Each file is written to ``<name>.tmp`` and renamed, so a reader never sees half a table.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vgtraj.errors import InputError
from vgtraj.fileio import atomic_path

TRACK_COLUMNS = {
    "clip": pa.string(), "frame": pa.int32(), "t": pa.float32(), "track_id": pa.int32(),
    "category": pa.string(), "x": pa.float32(), "y": pa.float32(), "heading": pa.float32(),
    "length": pa.float32(), "width": pa.float32(), "area": pa.float32(), "color_r": pa.uint8(),
    "color_g": pa.uint8(), "color_b": pa.uint8(), "rectangularity": pa.float32(),
    "circularity": pa.float32(), "touches_border": pa.bool_(), "occluded": pa.bool_(), "rel_vx": pa.float32(),
    "rel_vy": pa.float32(), "rel_ax": pa.float32(), "rel_ay": pa.float32(), "rel_speed": pa.float32(),
    "rel_accel": pa.float32(),
}
LIGHT_COLUMNS = {
    "clip": pa.string(), "frame": pa.int32(), "t": pa.float32(), "track_id": pa.int32(), "x": pa.float32(),
    "y": pa.float32(), "state": pa.int8(), "ego_speed": pa.float32(), "ego_yaw_rate": pa.float32(),
}


def safe_name(key: str) -> str:
    """A clip key as a file name (keys may hold '/')."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", key).strip("._") or "clip"


META_CLIP, META_FRAMES = b"vgtraj.clip", b"vgtraj.num_frames"


def to_table(columns: dict, schema: dict, clip: str | None = None, num_frames: int | None = None) -> pa.Table:
    table = pa.table({k: pa.array(np.asarray(columns[k]), type=t) for k, t in schema.items()})
    if clip is not None:
        table = table.replace_schema_metadata({META_CLIP: str(clip).encode(), META_FRAMES: str(int(num_frames)).encode()})
    return table


def _write(table: pa.Table, path: Path) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_tables(result, out_dir) -> tuple[Path, Path]:
    """Write an ExtractResult's two tables; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = safe_name(result.key)
    paths = out / f"{name}.tracks.parquet", out / f"{name}.lights.parquet"
    _write(to_table(result.tracks, TRACK_COLUMNS, result.key, result.num_frames), paths[0])
    _write(to_table(result.lights, LIGHT_COLUMNS, result.key, result.num_frames), paths[1])
    return paths


def _read_all(folder: Path, suffix: str, schema: dict) -> dict[str, np.ndarray]:
    files = sorted(folder.glob(f"*{suffix}"))
    tables = []
    for f in files:
        try:
            tables.append(pq.read_table(f, columns=list(schema)))
        except (pa.ArrowException, OSError) as exc:
            raise InputError(f, f"not a readable extraction table: {exc}") from None
    empty = pa.schema(list(schema.items())).empty_table()
    table = pa.concat_tables(tables) if tables else empty
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in schema}


def read_tables(folder) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """All clips' (tracks, lights) columns under ``folder``, concatenated."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such extraction folder (run `vgtraj extract SHARDS --out DIR` first)")
    return _read_all(folder, ".tracks.parquet", TRACK_COLUMNS), _read_all(folder, ".lights.parquet", LIGHT_COLUMNS)


def read_frame_counts(folder) -> dict[str, int]:
    """{clip key: frames} from every tracks table's metadata; a table without it is an InputError."""
    counts = {}
    for f in sorted(Path(folder).glob("*.tracks.parquet")):
        try:
            meta = pq.read_schema(f).metadata or {}
        except (pa.ArrowException, OSError) as exc:
            raise InputError(f, f"not a readable extraction table: {exc}") from None
        if META_CLIP not in meta or META_FRAMES not in meta:
            raise InputError(f, "no clip frame count in the table (written before vgtraj stored it); "
                                "re-run `vgtraj extract` so empty clips and frames count")
        try:
            counts[meta[META_CLIP].decode()] = int(meta[META_FRAMES])
        except ValueError:
            raise InputError(f, f"bad frame count {meta[META_FRAMES]!r} in the table metadata") from None
    return counts
