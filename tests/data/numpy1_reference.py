"""The object in ``numpy1-proto{2,4,5}.pickle``: every admitted dtype kind, scalar and container.

Those files were written by numpy 1.26.4 (``numpy.core`` names) with
``python tests/data/numpy1_reference.py tests/data`` in a venv holding that numpy; the tests build
the same object with the installed numpy and compare.
"""

import collections
import pickle
import sys

import numpy as np


def reference_object() -> dict:
    rng = np.random.RandomState(7)  # the legacy generator: same numbers under numpy 1 and 2
    arrays = {kind: (rng.rand(6) * 100).astype(kind) for kind in ("f2", "f4", "f8", "i1", "i2", "i4", "i8", "u1", "u2",
                                                                  "u4", "u8", "c8", "c16", "f16")}
    arrays.update({
        "bool": rng.rand(5) > 0.5, ">f8": np.arange(4, dtype=">f8"), "<i4": np.arange(3, dtype="<i4"),
        "fortran": np.asfortranarray(np.arange(12.0).reshape(3, 4)), "3d": np.arange(24, dtype=np.int16).reshape(2, 3, 4),
        "empty": np.zeros((0, 3), np.float32), "0d": np.array(2.5), "unicode": np.array(["ego", "car_1", "ünï"]),
        "bytes": np.array([b"ab", b"c"]), "strided": np.arange(10.0)[::2],
    })
    scalars = [np.float32(1.5), np.float64(-2.25), np.int64(3), np.uint8(200), np.bool_(True), np.str_("sdc"),
               np.bytes_(b"xy"), np.complex64(1 - 2j)]
    counts = collections.defaultdict(int, {"a": 2})
    lists = collections.defaultdict(list, {"b": [1, 2]})
    ordered = collections.OrderedDict([("z", 1), ("a", np.arange(2))])
    return {"arrays": arrays, "scalars": scalars, "counts": counts, "lists": lists, "ordered": ordered,
            "misc": (None, True, 7, 2**70, -1.5, 1 + 2j, "text", b"raw", bytearray(b"ba"), {1, 2}, frozenset({3}),
                     [b"", ""])}


if __name__ == "__main__":
    for protocol in (2, 4, 5):
        with open(f"{sys.argv[1]}/numpy1-proto{protocol}.pickle", "wb") as f:
            pickle.dump(reference_object(), f, protocol=protocol)
    print(np.__version__)
