"""TFRecord framing with masked CRC-32C checks, streamed record by record (constant memory).

Each record is ``uint64 length | masked crc(length) | payload | masked crc(payload)``, all little-endian
(``shared/formats/womd.md``). CRC-32C comes from ``google-crc32c`` (hardware accelerated) when it is
installed; otherwise from the numpy implementation below, which runs the byte-table update on
thousands of interleaved slices of the payload at once and folds the partial CRCs together with the
linearity of CRCs (crc(A||B) = shift(crc(A), |B|) xor crc(B) for a zero initial register).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator

import numpy as np

from vgtraj.errors import InputError
from vgtraj.fileio import atomic_path

_POLY = 0x82F63B78  # Castagnoli, reflected


def _make_table() -> np.ndarray:
    c = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        c = np.where(c & 1, (c >> 1) ^ np.uint32(_POLY), c >> 1).astype(np.uint32)
    return c


_TABLE = _make_table()
_TABLE_LIST = _TABLE.tolist()
_MAX_LANES = 4096


def _crc32c_small(data: bytes) -> int:
    c = 0xFFFFFFFF
    table = _TABLE_LIST
    for b in data:
        c = table[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def _feed(c: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Run the byte-table update over ``columns`` [L, M]: column j is byte j of each of M slices."""
    for col in columns:
        c = _TABLE[(c ^ col) & 0xFF] ^ (c >> 8)
    return c


def _shift_tables(columns: np.ndarray) -> np.ndarray:
    """4 x 256 lookup tables of the linear map whose images of the 32 unit registers are ``columns``."""
    bits = (np.arange(256)[:, None] >> np.arange(8)[None, :]) & 1  # [256, 8]
    out = np.zeros((4, 256), np.uint32)
    for k in range(4):
        cols = columns[8 * k : 8 * k + 8]
        out[k] = np.bitwise_xor.reduce(np.where(bits.astype(bool), cols[None, :], np.uint32(0)), axis=1)
    return out


def _apply(tables: np.ndarray, r: np.ndarray) -> np.ndarray:
    return tables[0][r & 0xFF] ^ tables[1][(r >> 8) & 0xFF] ^ tables[2][(r >> 16) & 0xFF] ^ tables[3][r >> 24]


def crc32c_numpy(data: bytes) -> int:
    """CRC-32C of ``data`` with numpy: O(len/lanes) vector steps instead of one Python step per byte."""
    n = len(data)
    lanes = 1 << max(0, min(_MAX_LANES.bit_length() - 1, (n // 256).bit_length() - 1))
    if n < 1024 or lanes < 4:
        return _crc32c_small(data)
    width = -(-n // lanes)  # bytes per slice
    pad = lanes * width - n
    # Leading zeros do not change a zero-initialised CRC; the usual ~0 initial register equals xoring
    # 0xFF into the first four data bytes, so every slice can start from a zero register.
    buf = np.zeros(lanes * width, np.uint8)
    buf[pad:] = np.frombuffer(data, np.uint8)
    buf[pad : pad + 4] ^= 0xFF
    columns = np.ascontiguousarray(buf.reshape(lanes, width).T).astype(np.uint32)
    start = np.zeros(lanes + 32, np.uint32)
    start[lanes:] = np.uint32(1) << np.arange(32, dtype=np.uint32)  # unit registers -> shift-by-width map
    extended = np.concatenate([columns, np.zeros((width, 32), np.uint32)], axis=1)
    state = _feed(start, extended)
    partial, shift_cols = state[:lanes], state[lanes:]
    while partial.size > 1:  # pairwise fold: crc(A||B) = shift_|B|(crc(A)) ^ crc(B)
        tables = _shift_tables(shift_cols)
        partial = _apply(tables, partial[0::2]) ^ partial[1::2]
        shift_cols = _apply(tables, shift_cols)  # the shift doubles for the next level
    return int(partial[0]) ^ 0xFFFFFFFF


try:  # a well-kept C implementation, when present
    import google_crc32c as _google_crc32c

    def crc32c(data: bytes) -> int:
        return _google_crc32c.value(bytes(data))

    CRC32C_IMPL = "google-crc32c"
except ImportError:  # pragma: no cover - depends on the environment
    crc32c = crc32c_numpy
    CRC32C_IMPL = "numpy"


def masked_crc(data: bytes) -> int:
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def iter_frames(path: str | os.PathLike) -> Iterator[tuple[int, bytes | None, InputError | None]]:
    """Yield ``(index, payload, None)`` per good record and ``(index, None, error)`` per bad one.

    A payload CRC mismatch spoils one record only (the framing holds), so reading goes on; a bad length
    header or a truncation loses the framing, so it is the last thing yielded.
    """
    size = os.path.getsize(path)
    with open(path, "rb") as stream:
        index = 0
        while True:
            offset = stream.tell()
            header = stream.read(12)
            if not header:
                return
            if len(header) < 12:
                problem = f"truncated record header at byte {offset} ({len(header)} of 12 bytes)"
                yield index, None, InputError(path, problem, record=index)
                return
            length, length_crc = struct.unpack("<QI", header)
            if masked_crc(header[:8]) != length_crc:
                problem = f"length CRC mismatch at byte {offset}: not a TFRecord, or its length header is corrupt"
                yield index, None, InputError(path, problem, record=index)
                return
            if offset + 16 + length > size:
                problem = (f"truncated record: header at byte {offset} announces {length} bytes, "
                           f"the file ends {size - offset - 12} bytes later")
                yield index, None, InputError(path, problem, record=index)
                return
            payload = stream.read(length)
            (payload_crc,) = struct.unpack("<I", stream.read(4))
            if masked_crc(payload) != payload_crc:
                problem = f"payload CRC mismatch ({length} bytes at byte {offset + 12}): the record is corrupt"
                yield index, None, InputError(path, problem, record=index)
            else:
                yield index, payload, None
            index += 1


def iter_records(path: str | os.PathLike) -> Iterator[bytes]:
    """The payloads of a TFRecord file, one at a time; the first bad record raises InputError."""
    for _, payload, error in iter_frames(path):
        if error is not None:
            raise error
        yield payload


def looks_like_tfrecord(head: bytes) -> bool:
    """True when the first 12 bytes of a file are a TFRecord length header with a valid CRC."""
    if len(head) < 12:
        return False
    return masked_crc(head[:8]) == struct.unpack("<I", head[8:12])[0]


def encode_record(payload: bytes) -> bytes:
    header = struct.pack("<Q", len(payload))
    return header + struct.pack("<I", masked_crc(header)) + payload + struct.pack("<I", masked_crc(payload))


def write_records(path: str | os.PathLike, payloads: Iterable[bytes]) -> int:
    """Write a TFRecord file atomically (``path.tmp`` then rename); return the number of records."""
    count = 0
    with atomic_path(path, fsync=True) as tmp, open(tmp, "wb") as stream:
        for payload in payloads:
            stream.write(encode_record(payload))
            count += 1
    return count
