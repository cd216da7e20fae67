"""TFRecord framing with masked CRC-32C checks, streamed record by record (constant memory).

Each record is ``uint64 length | masked crc(length) | payload | masked crc(payload)``, all little-endian
(``shared/formats/womd.md``). CRC-32C comes from ``google-crc32c`` (a hard dependency; hardware
accelerated). A length header is trusted only after its own CRC matches, and even then a payload is
read only when the file really holds it and it is at most :data:`MAX_RECORD_BYTES`: memory stays
bounded whatever the header says.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator

import google_crc32c

from vgtraj.errors import InputError
from vgtraj.fileio import atomic_path

MAX_RECORD_BYTES = 1 << 30  # a WOMD scenario is a few MB; a longer record is not one


def crc32c(data: bytes) -> int:
    return google_crc32c.value(bytes(data))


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
            if length > MAX_RECORD_BYTES:
                problem = (f"record at byte {offset} announces {length} bytes, more than the {MAX_RECORD_BYTES} "
                           "a scenario record may hold: refusing to read it")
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
