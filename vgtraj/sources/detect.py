"""Which reader a file needs, decided by its first bytes (names and extensions are not trusted)."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from vgtraj.errors import InputError
from vgtraj.sources.scenarionet import INDEX_FILES
from vgtraj.sources.tfrecord import looks_like_tfrecord

PICKLE, TFRECORD = "pickle", "tfrecord"


def detect_format(path: str | os.PathLike) -> str | None:
    """``"pickle"`` (protocol 2-5 header), ``"tfrecord"`` (valid length CRC) or None for anything else.

    Protocol 0/1 pickles have no header, so a ``.pkl`` name counts too (the restricted unpickler will
    refuse whatever it must: a hostile old-protocol file is reported, not silently passed over).
    """
    try:
        with open(path, "rb") as stream:
            head = stream.read(12)
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    if len(head) >= 2 and head[0] == 0x80 and 2 <= head[1] <= 5:
        return PICKLE
    if looks_like_tfrecord(head):
        return TFRECORD
    if Path(path).suffix in (".pkl", ".pickle") and head:
        return PICKLE
    return None


def expand_paths(paths: Iterable[str | os.PathLike], counts: dict | None = None) -> Iterator[tuple[Path, str]]:
    """(file, format) for every scene file named or found under a named folder (recursively, sorted).

    A file named explicitly must be a scene file; inside folders, other files (READMEs, indices) are
    passed over and counted as ``ignored``.
    """
    for given in paths:
        path = Path(given)
        if path.is_dir():
            for child in sorted(p for p in path.rglob("*") if p.is_file() and not p.name.startswith(".")):
                fmt = detect_format(child)
                if fmt is None or child.name in INDEX_FILES:
                    if counts is not None:
                        counts["ignored"] = counts.get("ignored", 0) + 1
                    continue
                yield child, fmt
        elif path.is_file():
            fmt = detect_format(path)
            if fmt is None:
                with open(path, "rb") as stream:
                    head = stream.read(2)
                problem = ("empty file" if not head else "gzip-compressed: decompress it first (gunzip)"
                           if head == b"\x1f\x8b" else "neither a WOMD TFRecord (length CRC) nor a pickle")
                raise InputError(path, f"{problem}: cannot read scenarios from it")
            yield path, fmt
        else:
            raise InputError(path, "no such file or folder")
