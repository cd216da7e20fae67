"""safe_pickle's final walk takes shortcuts (all-atom containers checked at once, memo-shared
containers walked once, the cycle mark kept in the same table): none of them may skip a check.

These files cannot crash the reader, so they load in this process (the gadgets that could are in
test_hostile_pickles, each in a child process).
"""

from __future__ import annotations

import gc
import pickle
import struct

import numpy as np
import pytest
from test_hostile_pickles import (
    APPEND,
    EMPTY_DICT,
    EMPTY_LIST,
    MARK,
    MC,
    P2,
    REDUCE,
    SETITEM,
    STOP,
    glob,
    num,
    text,
    tup,
)

from vgtraj.errors import InputError
from vgtraj.sources import safe_pickle

CTOR = glob(MC, "scalar")  # an admitted global: a constructor, never data
FLOATS = MARK + b"".join(b"G" + struct.pack(">d", i) for i in range(1000)) + b"e"  # BINFLOAT x 1000, APPENDS

BEHIND_FAST_PATHS = {
    "a constructor after 1000 floats in a list": EMPTY_LIST + FLOATS + CTOR + APPEND,
    "a constructor as a dict key after a str key": EMPTY_DICT + text("a") + num(1) + SETITEM + CTOR + num(2) + SETITEM,
    "a constructor in a tuple that is a dict key": EMPTY_DICT + tup(text("a"), CTOR) + num(1) + SETITEM,
    "a constructor in a frozenset that is a dict key": EMPTY_DICT + glob("builtins", "frozenset") + tup(
        EMPTY_LIST + num(1) + APPEND + CTOR + APPEND) + REDUCE + num(1) + SETITEM,
    "a constructor in a set after ints": glob("builtins", "set") + tup(EMPTY_LIST + num(1) + APPEND + num(2) + APPEND
                                                                        + CTOR + APPEND) + REDUCE,
    "a constructor in a tuple after floats": tup(num(1), num(2), CTOR),
}


@pytest.mark.parametrize("name", list(BEHIND_FAST_PATHS))
def test_non_data_is_refused_wherever_it_hides(tmp_path, name):
    path = tmp_path / "odd.pkl"
    path.write_bytes(P2 + BEHIND_FAST_PATHS[name] + STOP)
    with pytest.raises(InputError, match="which is not data") as caught:
        safe_pickle.load(path)
    assert str(caught.value).startswith(f"{path}: ")


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_memo_shared_containers_are_resolved_once_and_stay_shared(tmp_path, engine):
    pair = (np.arange(6.0).reshape(2, 3), "x")
    want = {"twice": [pair, pair], "again": pair, "floats": [0.5] * 1000, "keys": {(1, "a"): frozenset({2})}}
    path = tmp_path / "shared.pkl"
    path.write_bytes(pickle.dumps(want, protocol=4))
    got = safe_pickle.load(path, engine=engine)
    assert got["twice"][0] is got["twice"][1] is got["again"]  # one replacement tuple, used everywhere
    assert type(got["again"][0]) is np.ndarray and np.array_equal(got["again"][0], pair[0])
    assert got["floats"] == want["floats"] and got["keys"] == want["keys"]


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_a_dict_reached_again_below_itself_is_a_cycle(tmp_path, engine):
    scene = {"id": "x", "tracks": {}}
    scene["tracks"]["ego"] = [scene]
    path = tmp_path / "cycle.pkl"
    path.write_bytes(pickle.dumps(scene, protocol=4))
    with pytest.raises(InputError, match="cycle"):
        safe_pickle.load(path, engine=engine)


@pytest.mark.parametrize("enabled", [True, False])
def test_garbage_collection_is_as_the_caller_left_it_after_good_and_bad_loads(tmp_path, enabled):
    good, bad = tmp_path / "good.pkl", tmp_path / "bad.pkl"
    good.write_bytes(pickle.dumps({"a": np.zeros(3)}, protocol=4))
    bad.write_bytes(good.read_bytes()[:-5])
    was = gc.isenabled()
    try:
        gc.enable() if enabled else gc.disable()
        safe_pickle.load(good)
        assert gc.isenabled() is enabled
        with pytest.raises(InputError):
            safe_pickle.load(bad)
        assert gc.isenabled() is enabled
    finally:
        gc.enable() if was else gc.disable()
