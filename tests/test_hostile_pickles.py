"""Hand-built hostile pickles, one per way to abuse an admitted global, each read in a child process.

Every gadget must end in exactly one InputError that names the file: no crash (signal), no hang, no
other exception, no object of the attacker's making, and no memory blow-up. The gadgets are raw
pickle opcodes (protocol 2 framing), written the way an attacker would write them rather than
produced by ``pickle.dumps``, so they can say things numpy itself never writes.
"""

from __future__ import annotations

import pickle
import struct

import numpy as np
import pytest
from isolated import run_cases

P2, STOP = b"\x80\x02", b"."
MARK, TUPLE, REDUCE, BUILD, NONE = b"(", b"t", b"R", b"b", b"N"
TRUE, FALSE, EMPTY_LIST, EMPTY_DICT, APPEND, SETITEM = b"\x88", b"\x89", b"]", b"}", b"a", b"s"
MC, NUM = "numpy.core.multiarray", "numpy.core.numeric"


def glob(module: str, name: str) -> bytes:
    return f"c{module}\n{name}\n".encode()


def text(value: str) -> bytes:
    raw = value.encode()
    return b"X" + struct.pack("<I", len(raw)) + raw


def raw(data: bytes) -> bytes:
    return b"B" + struct.pack("<I", len(data)) + data


def num(n: int) -> bytes:
    return f"I{n}\n".encode()


def tup(*items: bytes) -> bytes:
    return MARK + b"".join(items) + TUPLE


def put(i: int) -> bytes:
    return b"r" + struct.pack("<I", i)


def get(i: int) -> bytes:
    return b"j" + struct.pack("<I", i)


def dtype(typestr: str, *state: bytes, args: bytes | None = None) -> bytes:
    """numpy.dtype(typestr, False, True) then BUILD with ``state`` (numpy's own form is
    (3, endian, None, None, None, elsize, alignment, flags))."""
    made = glob("numpy", "dtype") + (args or tup(text(typestr), FALSE, TRUE)) + REDUCE
    return made + (tup(*state) + BUILD if state else b"")


def plain_state(endian="<", elsize=-1, align=-1, flags=0) -> tuple[bytes, ...]:
    return num(3), text(endian), NONE, NONE, NONE, num(elsize), num(align), num(flags)


F8 = dtype("f8", *plain_state())
U1 = dtype("U1", *plain_state("<", 4, 4, 8))
B1 = dtype("b1", *plain_state("|"))
OBJ_FLAGS0 = dtype("O8", *plain_state("|", flags=0))  # an object dtype that claims to hold no references
OBJ = dtype("O8", *plain_state("|", flags=63))  # numpy's honest object dtype
POINTER = b"AAAAAAAA"  # what numpy would dereference as a PyObject*


def reconstruct(module=MC) -> bytes:
    return glob(module, "_reconstruct") + tup(glob("numpy", "ndarray"), tup(num(0)), raw(b"b")) + REDUCE


def array(shape: bytes, dt: bytes, data: bytes, fortran: bytes = FALSE, version: bytes = num(1)) -> bytes:
    return reconstruct() + tup(version, shape, dt, fortran, data) + BUILD


def scalar(dt: bytes, data: bytes, module=MC) -> bytes:
    return glob(module, "scalar") + tup(dt, data) + REDUCE


def frombuffer(data: bytes, dt: bytes, shape: bytes, order="C") -> bytes:
    return glob(NUM, "_frombuffer") + tup(data, dt, shape, text(order)) + REDUCE


def shared_tuple_bomb(levels: int = 5, width: int = 1000) -> bytes:
    """A tuple whose repr would be width**levels items long, in a few kB (each level memo-shared)."""
    t = (1,)
    for _ in range(levels):
        t = (t,) * width
    return pickle.dumps(t, protocol=2)[2:-1]  # opcodes only: no header, no STOP


def nested_lists(depth: int) -> bytes:
    return EMPTY_LIST * depth + APPEND * (depth - 1)


GADGETS: dict[str, bytes] = {
    # -- numpy.dtype: forged flags, kinds outside the list, forged sizes, state not numpy's form
    "object dtype with flags 0, read by scalar()": scalar(OBJ_FLAGS0, raw(POINTER)),
    "object dtype with flags 0, numpy._core paths": scalar(OBJ_FLAGS0, raw(POINTER), "numpy._core.multiarray"),
    "object dtype with flags 0, read by _frombuffer()": frombuffer(raw(POINTER), OBJ_FLAGS0, tup(num(1))),
    "object dtype with flags 0, read by _reconstruct+BUILD": array(tup(num(1)), OBJ_FLAGS0, raw(POINTER)),
    "object dtype (honest flags), array of ints": array(tup(num(2)), OBJ, EMPTY_LIST + num(1) + APPEND + num(2) + APPEND),
    "object dtype (honest flags), scalar holding a list": scalar(OBJ, EMPTY_LIST),
    "structured dtype with an object field": array(tup(num(1)), dtype("V8", num(3), text("|"), NONE, tup(text("a")),
                                                   EMPTY_DICT + text("a") + tup(OBJ, num(0)) + SETITEM,
                                                   num(8), num(1), num(63)), raw(POINTER)),
    "structured dtype with an object field, flags 0": array(tup(num(1)), dtype(
        "V8", num(3), text("|"), NONE, tup(text("a")), EMPTY_DICT + text("a") + tup(OBJ_FLAGS0, num(0)) + SETITEM,
        num(8), num(1), num(0)), raw(POINTER)),
    "plain void dtype V8": array(tup(num(1)), dtype("V8", *plain_state("|", 8, 1, 0)), raw(b"\0" * 8)),
    "datetime dtype M8 (version-4 state)": array(tup(num(1)), dtype(
        "M8", num(4), text("<"), NONE, NONE, NONE, num(-1), num(-1), num(0),
        tup(NONE, tup(raw(b"s"), num(1), num(1), num(1)))), raw(b"\0" * 8)),
    "dtype with metadata (9-element state)": array(tup(num(1)), dtype(
        "f8", *plain_state(), EMPTY_DICT + text("x") + num(1) + SETITEM), raw(b"\0" * 8)),
    "fixed-size dtype with a forged elsize": array(tup(num(2)), dtype("f8", *plain_state("<", 64, 8, 0)), raw(b"\0" * 16)),
    "unicode dtype with a forged elsize": array(tup(num(1)), dtype("U1", *plain_state("<", 4096, 4, 8)), raw(b"a\0\0\0")),
    "dtype asking for aligned fields": array(tup(num(1)), dtype("f8", *plain_state(), args=tup(text("f8"), TRUE, TRUE)),
                                            raw(b"\0" * 8)),
    "dtype BUILT twice (honest object, then flags 0)": scalar(OBJ + tup(*plain_state("|", flags=0)) + BUILD,
                                                             raw(POINTER)),
    "dtype state that is a shared-tuple bomb (repr of 10**15 items)": scalar(
        glob("numpy", "dtype") + tup(text("f8"), FALSE, TRUE) + REDUCE + shared_tuple_bomb() + BUILD, raw(b"\0" * 8)),
    "float dtype claiming object flags (63)": array(tup(num(1)), dtype("f8", *plain_state(flags=63)), raw(b"\0" * 8)),
    "one-byte dtype given a byte order": array(tup(num(1)), dtype("i1", *plain_state("<")), raw(b"\0")),
    "dtype BUILT twice (same honest state)": scalar(F8 + tup(*plain_state()) + BUILD, raw(b"\0" * 8)),
    "dtype never given its state": glob("numpy", "dtype") + tup(text("f8"), FALSE, TRUE) + REDUCE,
    "dtype used by an array before its BUILD": (glob("numpy", "dtype") + tup(text("f8"), FALSE, TRUE) + REDUCE + put(0)
                                               + b"0" + array(tup(num(1)), get(0), raw(b"\0" * 8))
                                               + get(0) + tup(*plain_state()) + BUILD + b"0"),
    # -- numpy.core.multiarray._reconstruct + BUILD: sizes, shapes, state form, repeated BUILD
    "array data shorter than its shape": array(tup(num(10)), F8, raw(b"\0" * 8)),
    "array data longer than its shape": array(tup(num(1)), F8, raw(b"\0" * 16)),
    "negative shape": array(tup(num(-1)), F8, raw(b"")),
    "huge shape (2**62 x 2**62)": array(tup(num(2**62), num(2**62)), F8, raw(b"")),
    "huge zero-size shape (2**62 x 0)": array(tup(num(2**62), num(0)), F8, raw(b"")),
    "shape holding a string": array(tup(text("3")), F8, raw(b"\0" * 24)),
    "array state version 2": array(tup(num(1)), F8, raw(b"\0" * 8), version=num(2)),
    "array data given as str": array(tup(num(1)), F8, text("AAAAAAAA")),
    "fortran flag that is not a bool": array(tup(num(1)), F8, raw(b"\0" * 8), fortran=num(2)),
    "unicode array with code point 0xFFFFFFFF": array(tup(num(1)), U1, raw(b"\xff\xff\xff\xff")),
    "bool array holding 2": array(tup(num(1)), B1, raw(b"\x02")),
    "array BUILT twice (second: object flags 0)": array(tup(num(1)), F8, raw(b"\0" * 8))
    + tup(num(1), tup(num(1)), OBJ_FLAGS0, FALSE, raw(POINTER)) + BUILD,
    "array BUILT twice (same honest state)": array(tup(num(1)), F8, raw(b"\0" * 8))
    + tup(num(1), tup(num(1)), F8, FALSE, raw(b"\0" * 8)) + BUILD,
    "array never given its state": reconstruct(),
    "_reconstruct of a class other than ndarray": glob(MC, "_reconstruct") + tup(glob("builtins", "dict"), tup(num(0)),
                                                                               raw(b"b")) + REDUCE,
    "_reconstruct with typecode O": glob(MC, "_reconstruct") + tup(glob("numpy", "ndarray"), tup(num(0)), raw(b"O"))
    + REDUCE,
    # -- numpy.core.numeric._frombuffer and numpy.core.multiarray.scalar (REDUCE-only: no BUILD allowed)
    "BUILD on a _frombuffer array (object flags 0 state)": frombuffer(raw(b"\0" * 8), F8, tup(num(1)))
    + tup(num(1), tup(num(1)), OBJ_FLAGS0, FALSE, raw(POINTER)) + BUILD,
    "_frombuffer with a shape larger than its bytes": frombuffer(raw(b"\0" * 8), F8, tup(num(1000))),
    "_frombuffer with order K": frombuffer(raw(b"\0" * 8), F8, tup(num(1)), "K"),
    "BUILD on a numpy scalar": scalar(F8, raw(b"\0" * 8)) + tup(F8, raw(POINTER)) + BUILD,
    "scalar with 3 bytes for a float64": scalar(F8, raw(b"\0" * 3)),
    # -- builtins, collections, _codecs
    "defaultdict with a numpy factory": glob("collections", "defaultdict") + tup(glob(MC, "scalar")) + REDUCE,
    "defaultdict factory swapped by BUILD slot state": (
        glob("collections", "defaultdict") + tup(glob("builtins", "list")) + REDUCE
        + tup(NONE, EMPTY_DICT + text("default_factory") + glob(MC, "scalar") + SETITEM) + BUILD),
    "OrderedDict given attributes by BUILD": (glob("collections", "OrderedDict") + tup() + REDUCE
                                              + EMPTY_DICT + text("x") + num(1) + SETITEM + BUILD),
    "_codecs.encode with a non-latin-1 codec": glob("_codecs", "encode") + tup(text("abc"), text("rot13")) + REDUCE,
    "bytearray(2**30) (1 GiB, zero-filled)": glob("builtins", "bytearray") + tup(num(2**30)) + REDUCE,
    "bytes(2**30) through NEWOBJ": glob("builtins", "bytes") + tup(num(2**30)) + b"\x81",
    "str() of a placeholder (address leak)": glob("builtins", "str") + tup(reconstruct()) + REDUCE,
    "numpy.ndarray called directly (10**9 elements)": glob("numpy", "ndarray") + tup(tup(num(10**9))) + REDUCE,
    "OrderedDict called with a dtype": glob("collections", "OrderedDict") + tup(F8) + REDUCE,
    "builtins.int of a 5000-digit string": glob("builtins", "int") + tup(text("9" * 5000)) + REDUCE,
    "__builtin__.long of a 5000-digit string": glob("__builtin__", "long") + tup(text("9" * 5000)) + REDUCE,
    "builtins.float of an array": glob("builtins", "float") + tup(array(tup(num(1)), F8, raw(b"\0" * 8))) + REDUCE,
    "builtins.complex of a dtype": glob("builtins", "complex") + tup(F8) + REDUCE,
    "builtins.bool of an array (truth value of numpy data)": glob("builtins", "bool") + tup(
        array(tup(num(2)), F8, raw(b"\0" * 16))) + REDUCE,
    "builtins.list of the ndarray name": glob("builtins", "list") + tup(glob("numpy", "ndarray")) + REDUCE,
    "builtins.tuple of a constructor": glob("builtins", "tuple") + tup(glob(MC, "scalar")) + REDUCE,
    "builtins.dict of an array": glob("builtins", "dict") + tup(array(tup(num(1)), F8, raw(b"\0" * 8))) + REDUCE,
    "builtins.set of a list holding an array": glob("builtins", "set") + tup(
        EMPTY_LIST + array(tup(num(1)), F8, raw(b"\0" * 8)) + APPEND) + REDUCE,
    "builtins.frozenset of a list holding a dtype": glob("builtins", "frozenset") + tup(EMPTY_LIST + F8 + APPEND) + REDUCE,
    "a constructor smuggled in as a value": EMPTY_LIST + glob(MC, "_reconstruct") + APPEND,
    "BUILD rebinding an admitted constructor's function": glob("numpy._core.multiarray", "_reconstruct") + tup(
        NONE, EMPTY_DICT + text("fn") + glob("builtins", "int") + SETITEM) + BUILD,
    "BUILD rebinding an admitted builtin's type": glob("builtins", "set") + tup(
        NONE, EMPTY_DICT + text("type") + glob("builtins", "int") + SETITEM) + BUILD,
    "BUILD on the ndarray name": glob("numpy", "ndarray") + tup(NONE, EMPTY_DICT + text("x") + num(1) + SETITEM) + BUILD,
    "a global outside the list (numpy.frombuffer)": glob("numpy", "frombuffer") + tup(raw(POINTER)) + REDUCE,
    "a dotted attribute of an admitted global": (b"\x80\x04" + b"\x8c\x05numpy" + b"\x8c\x12dtype.__setstate__" + b"\x93"),
    # -- the unpickler itself: memo, lengths, containers
    "memo index 2**27 (LONG_BINPUT: 2 GiB memo)": NONE + put(2**27),
    "memo index 2**27 (text PUT)": NONE + f"p{2**27}\n".encode(),
    "BINBYTES8 announcing 2**40 bytes": b"\x80\x04\x8e" + struct.pack("<Q", 2**40) + b"abc",
    "a 5000-digit integer": b"I" + b"9" * 5000 + b"\n",
    "an extension code (EXT1)": b"\x82\x01",
    "a persistent id": b"Pfoo\n",
    "a list that contains itself": EMPTY_LIST + put(0) + get(0) + APPEND,
    "a tuple cycle around an array": (EMPTY_LIST + put(0) + tup(get(0), array(tup(num(1)), F8, raw(b"\0" * 8)))
                                      + APPEND),
    "an array as a dict key": EMPTY_DICT + array(tup(num(1)), F8, raw(b"\0" * 8)) + NONE + SETITEM,
    "lists nested 100000 deep": nested_lists(100_000),
}


def _outcomes(tmp_path_factory, reader):
    folder = tmp_path_factory.mktemp(reader)
    cases = []
    for i, body in enumerate(GADGETS.values()):
        path = folder / f"gadget_{i:02d}.pkl"
        path.write_bytes((body if body.startswith(b"\x80") else P2 + body) + STOP)
        cases.append({"reader": reader, "path": str(path)})
    return dict(zip(GADGETS, run_cases(cases))), {name: c["path"] for name, c in zip(GADGETS, cases)}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    return {reader: _outcomes(tmp_path_factory, reader) for reader in ("pickle", "pickle-python")}


@pytest.mark.parametrize("reader", ["pickle", "pickle-python"])
@pytest.mark.parametrize("name", list(GADGETS))
def test_gadget_gives_one_named_input_error(outcomes, reader, name):
    results, paths = outcomes[reader]
    result = results[name]
    assert result["outcome"] == "error", result
    assert result["message"].startswith(paths[name] + ": "), result
    assert result["rss_growth_mb"] < 200, result  # no allocation in proportion to a hostile number


# -- scenes whose pickle is small but whose mapping would multiply memory (memo-shared references)

def _scene(frames=2000, tracks=None, lanes=None, **meta):
    t = frames
    state = {"position": np.zeros((t, 3)), "heading": np.zeros(t), "length": np.ones(t), "width": np.ones(t),
             "valid": np.ones(t, bool)}
    track = {"type": "VEHICLE", "state": state}
    return {"id": "amp", "metadata": {"ts": np.arange(t) * 0.1, "sdc_id": "ego", "dataset": "x", **meta},
            "tracks": {"ego": track, **(tracks or {})}, "map_features": lanes or {}}


def _shared_tracks():
    d = _scene()
    return _scene(tracks={f"a{i}": d["tracks"]["ego"] for i in range(200_000)})  # 200k x 2000 frames, shared


def _shared_polyline():
    poly = np.zeros((100_000, 3))
    return _scene(frames=10, lanes={str(i): {"type": "LANE_SURFACE_STREET", "polyline": poly} for i in range(20_000)})


def _nested_list_polyline():
    row = [0.0] * 100_000
    return _scene(frames=10, lanes={"1": {"type": "LANE_SURFACE_STREET", "polyline": [row] * 100_000}})


def _huge_text_id():
    big = ("x" * 1000,) * 1000
    return _scene(frames=10, sdc_id=(big,) * 1000)  # str() of it would be 10**9 characters


SCENES = {
    "200k tracks sharing one 2000-frame state (8 GB of columns)": _shared_tracks,
    "20k lanes sharing one 100k-point polyline (24 GB)": _shared_polyline,
    "a polyline of 100k references to one 100k-float list (80 GB)": _nested_list_polyline,
    "an sdc_id that is a shared tuple (1e9 characters as text)": _huge_text_id,
}


@pytest.fixture(scope="module")
def scene_outcomes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenes")
    cases = []
    for i, make in enumerate(SCENES.values()):
        path = folder / f"sd_amp_{i}.pkl"
        path.write_bytes(pickle.dumps(make(), protocol=4))
        assert path.stat().st_size < 20e6
        cases.append({"reader": "scenarionet", "path": str(path)})
    return dict(zip(SCENES, run_cases(cases))), dict(zip(SCENES, (c["path"] for c in cases)))


@pytest.mark.parametrize("name", list(SCENES))
def test_memo_shared_scene_is_refused_in_bounded_memory(scene_outcomes, name):
    results, paths = scene_outcomes
    result = results[name]
    assert result["outcome"] == "error" and result["message"].startswith(paths[name] + ": "), result
    assert result["rss_growth_mb"] < 300, result


def test_a_hostile_file_cannot_change_how_later_files_load(tmp_path):
    """The admitted globals are shared objects: a file that tries to rebind them is refused and the
    next file, read by the same process, still loads (a poisoned table would break every later scene)."""
    good = tmp_path / "good.pkl"
    good.write_bytes(pickle.dumps({"ts": np.arange(3.0), "ids": {1, 2}}, protocol=2))  # numpy._core, builtins.set
    assert b"numpy._core.multiarray\n_reconstruct" in good.read_bytes() and b"__builtin__\nset" in good.read_bytes()
    cases = [{"reader": "pickle", "path": str(good)}]
    for name in ("BUILD rebinding an admitted constructor's function", "BUILD rebinding an admitted builtin's type"):
        path = tmp_path / f"poison{len(cases)}.pkl"
        path.write_bytes(P2 + GADGETS[name] + STOP)
        cases += [{"reader": "pickle", "path": str(path)}, {"reader": "pickle", "path": str(good)}]
    results = run_cases(cases)
    assert [r["outcome"] for r in results] == ["ok", "error", "ok", "error", "ok"], results
