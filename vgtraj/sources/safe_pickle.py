"""Pickles from other people's machines -> builtins and numpy arrays, without running or trusting them.

A pickle is a small program: GLOBAL names a callable, REDUCE calls it, BUILD hands the result a
state through its ``__setstate__``. Refusing names like ``os.system`` is not enough: numpy's own
dtype and array ``__setstate__`` trust their input, and a pickle that names only ``numpy.dtype`` and
``numpy.core.multiarray.scalar`` can BUILD an object dtype whose flags say it holds no references and
make numpy read 8 attacker bytes as a ``PyObject*`` (a crash, or a live object of the attacker's
choosing). So this loader never lets numpy see untrusted state:

* **Names.** :func:`find_class` knows the table :data:`ADMITTED` and nothing else. Every entry is
  a constructor of this module that checks its arguments, never numpy's or the standard library's
  own callable (none of them is a class, so NEWOBJ cannot call ``__new__`` on them either; they are
  shared by every load, so they refuse BUILD, which could otherwise rebind their attributes).
* **State.** While the pickle runs, no numpy object exists. ``numpy.dtype(...)`` and
  ``_reconstruct(...)`` give inert placeholders; their ``__setstate__`` accepts exactly the one
  state numpy itself writes and refuses anything else (a second BUILD included). Dtypes are made by
  ``np.dtype(typestring)`` from a fixed list of kinds: bool, signed and unsigned integers, floats,
  complex, fixed-width bytes and unicode; never object, void/structured, datetime, metadata or
  user-defined dtypes; byte order and sizes must be what numpy writes for that kind, and the flags
  are checked, never applied. Arrays and scalars are built with ``np.frombuffer`` + ``reshape`` from a
  ``bytes`` payload whose length must equal shape x itemsize (bool bytes must be 0/1, unicode code
  points valid), then copied so each array owns writable memory.
* **Afterwards** a walk swaps every placeholder for its value, refuses placeholders that never got
  a state, cycles, nesting deeper than :data:`MAX_DEPTH`, defaultdict factories outside builtin
  types, OrderedDicts given attributes, and anything that is not data (a constructor smuggled in as
  a value). What comes back holds only builtin containers and scalars, numpy arrays and scalars.
* **Memory.** CPython's C unpickler grows its memo to twice any index a PUT names, zero-filled:
  a 9-byte pickle can make it write 16 GiB. With the C engine the load therefore runs under a
  temporary ``RLIMIT_DATA`` cap of what the process holds plus ``256 MiB + 64 x file size``, so a
  hostile index or length ends as a MemoryError (an InputError here) instead of exhausting the
  machine. The cap is process-wide while one file loads: another thread allocating past it in that
  window gets a MemoryError too (vgtraj loads scenes from one thread). Where the cap cannot be set
  (not Linux), or where ``copyreg`` extension codes are registered (EXT opcodes could then reach a
  cached object without :func:`find_class`), the pure-Python engine runs instead: its memo is a dict,
  indices past the file's size are refused, and so are EXT opcodes (~4x slower than the C engine,
  which is itself ~2x slower than an unchecked ``pickle.load``). Cyclic garbage collection is paused
  during a load (tens of thousands of fresh containers, none of them garbage).

Every refusal, truncation or oddity becomes one :class:`~vgtraj.errors.InputError` naming the file.
Time is bounded by the file's size except for one known case: many integer dict keys crafted to
share a hash make building that dict quadratic (CPython's own dict; the CLI can be interrupted).
"""

from __future__ import annotations

import _compat_pickle
import collections
import copyreg
import gc
import math
import os
import pickle
import re
import reprlib
import sys
from contextlib import contextmanager
from types import NoneType

import numpy as np

from vgtraj.errors import InputError

MAX_DEPTH = 64  # ScenarioNet scenes nest about 6 deep
MAX_DIM = 2**31  # per array axis
MAX_NDIM = 32
_CAP_BASE, _CAP_PER_BYTE = 256 << 20, 64  # RLIMIT_DATA headroom during one load (see module docstring)


class Refused(Exception):
    """The pickle asks for something numpy or ScenarioNet never writes (the message says what)."""


# ---------------------------------------------------------------------------------------- dtypes

_TYPESTRING = re.compile(r"b1|[iu][1248]|f(?:2|4|8|16)|c(?:8|16|32)|[SU][1-9][0-9]{0,5}")
_DTYPES: dict[tuple[str, str], tuple[np.dtype, tuple]] = {}  # (typestring, byte order) -> (dtype, state)
_ENDIANS = ("<", ">", "|")


def _base_dtype(typestring) -> np.dtype:
    if type(typestring) is not str or not _TYPESTRING.fullmatch(typestring):
        raise Refused(f"dtype {_brief(typestring)} is not an admitted kind (bool, int, uint, float, complex, "
                      "fixed-width bytes or unicode)")
    try:
        d = np.dtype(typestring)
    except TypeError:
        raise Refused(f"dtype {typestring!r} does not exist on this platform") from None
    if d.str[1:] != typestring or d.hasobject or d.fields is not None or d.subdtype is not None:
        raise Refused(f"dtype {typestring!r} is not an admitted kind")
    return d


def _expected(typestring: str, endian: str) -> tuple[np.dtype, tuple]:
    """The dtype for (typestring, byte order) and the BUILD state numpy itself writes for it."""
    key = (typestring, endian)
    if key not in _DTYPES:
        base = _base_dtype(typestring)
        d = base if endian == "|" else base.newbyteorder(endian)
        _DTYPES[key] = (d, d.__reduce__()[2])
    return _DTYPES[key]


def _same(value, expected) -> bool:
    """``value == expected`` with the same types throughout (no True for 1, no subclasses, no __eq__ of theirs)."""
    if type(expected) is tuple:
        return (type(value) is tuple and len(value) == len(expected)
                and all(_same(a, b) for a, b in zip(value, expected)))
    return type(value) is type(expected) and value == expected


class _Placeholder:
    """Where numpy would have put an object while the pickle runs; the final walk swaps in ``value``.

    Unhashable, so it can never be a dict key or set member (places the walk would have to rebuild).
    """

    __slots__ = ("value",)
    __hash__ = None  # type: ignore[assignment]
    kind = "value"

    def __init__(self, value=None):
        self.value = value

    def __repr__(self) -> str:  # no address: nothing in a load may learn where objects live
        return f"<{self.kind} placeholder>"

    def __setstate__(self, state):
        raise Refused(f"BUILD applied to a numpy {self.kind} made by _frombuffer/scalar, which take no state")


class _Dtype(_Placeholder):
    __slots__ = ("typestring",)
    kind = "dtype"

    def __setstate__(self, state):
        if self.value is not None:
            raise Refused("BUILD applied twice to one numpy.dtype")
        endian = state[1] if type(state) is tuple and len(state) > 1 else None
        if type(endian) is not str or endian not in _ENDIANS:
            raise Refused(f"numpy.dtype({self.typestring!r}) state is not numpy's (version, byte order, ...) form")
        d, expected = _expected(self.typestring, endian)
        if not _same(state, expected):
            raise Refused(f"numpy.dtype({self.typestring!r}) state {_brief(state)} is not the {_brief(expected)} numpy "
                          "writes (forged flags, sizes, fields or metadata)")
        self.value = d


def _dtype(typestring, align=False, copy=True):
    """``numpy.dtype(typestring, align, copy)`` as numpy pickles it; the state comes by BUILD."""
    if not (_same((align, copy), (False, True)) or _same((align, copy), (0, 1))):
        raise Refused("numpy.dtype with aligned fields (not an admitted kind)")
    _base_dtype(typestring)
    made = _Dtype()
    made.typestring = typestring
    return made


def _built_dtype(value, what: str) -> np.dtype:
    if type(value) is not _Dtype:
        raise Refused(f"{what} dtype is not a numpy.dtype ({type(value).__name__})")
    if value.value is None:
        raise Refused(f"{what} uses a numpy.dtype before its state was given (BUILD)")
    return value.value


# ------------------------------------------------------------------------------- arrays and scalars

def _count(shape, what: str) -> int:
    if type(shape) is tuple:  # fast paths for the 1-D and 2-D shapes scenes are made of
        if len(shape) == 2:
            a, b = shape
            if type(a) is int and type(b) is int and 0 <= a < MAX_DIM and 0 <= b < MAX_DIM:
                return a * b
        elif len(shape) == 1:
            a = shape[0]
            if type(a) is int and 0 <= a < MAX_DIM:
                return a
    ok = type(shape) is tuple and len(shape) <= MAX_NDIM
    for n in shape if ok else ():
        if type(n) is not int or not 0 <= n < MAX_DIM:
            ok = False
            break
    if not ok:
        raise Refused(f"{what} shape {_brief(shape)} is not a tuple of at most {MAX_NDIM} sizes in [0, 2**31)")
    return math.prod(shape)


def _from_bytes(data, dtype: np.dtype, shape, order: str, what: str) -> np.ndarray:
    """An array that owns a copy of ``data``, after checking that shape x itemsize is its length."""
    if type(data) is not bytes and type(data) is not bytearray:
        raise Refused(f"{what} data is a {type(data).__name__}, not bytes")
    count = _count(shape, what)
    if count * dtype.itemsize != len(data):
        raise Refused(f"{what} of shape {shape} and dtype {dtype} needs {count * dtype.itemsize} bytes, "
                      f"the pickle gives {len(data)}")
    kind = dtype.kind
    if kind == "b" and data.translate(None, b"\x00\x01"):
        raise Refused(f"{what} of dtype bool holds bytes other than 0 and 1")
    if kind == "U" and count:
        points = np.frombuffer(data, np.dtype("u4").newbyteorder(dtype.byteorder if dtype.byteorder != "|" else "="))
        if points.max() > 0x10FFFF:
            raise Refused(f"{what} of dtype {dtype} holds a code point past U+10FFFF")
    if not count:
        return np.empty(shape, dtype, order=order)
    # a read-only view of exactly len(data) bytes (checked above), then a copy that owns writable memory
    if order == "C":
        return np.ndarray(shape, dtype, data).copy()
    return np.ndarray(shape, dtype, data, order=order).copy(order=order)


class _Array(_Placeholder):
    __slots__ = ()
    kind = "array"

    def __setstate__(self, state):
        if self.value is not None:
            raise Refused("BUILD applied twice to one numpy array")
        if type(state) is not tuple or len(state) != 5:
            raise Refused(f"numpy array state {_brief(state)} is not numpy's (1, shape, dtype, fortran, bytes)")
        version, shape, dtype, fortran, data = state
        if type(version) is not int or version != 1 or type(fortran) is not bool:
            raise Refused(f"numpy array state version {version!r} / fortran flag {fortran!r} is not numpy's (1, bool)")
        d = dtype.value if type(dtype) is _Dtype else None  # the usual case without a call
        self.value = _from_bytes(data, d if d is not None else _built_dtype(dtype, "array"), shape,
                                 "F" if fortran else "C", "array")


class _NdarrayName:
    """What ``numpy.ndarray`` resolves to: only a marker for ``_reconstruct``'s first argument."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "<numpy.ndarray name>"

    def __setstate__(self, state):
        _refuse_build_on_global(self)


_NDARRAY = _NdarrayName()


def _reconstruct(cls, shape, typecode):
    """``numpy.core.multiarray._reconstruct(ndarray, (0,), b'b')``: an empty array whose state follows."""
    if not (cls is _NDARRAY and type(shape) is tuple and shape == (0,) and type(shape[0]) is int
            and type(typecode) is bytes and typecode == b"b"):
        raise Refused(f"_reconstruct({_brief(cls)}, {_brief(shape)}, {_brief(typecode)}) is not numpy's "
                      "_reconstruct(ndarray, (0,), b'b')")
    return _Array()


def _frombuffer(buffer, dtype, shape, order):
    """``numpy.core.numeric._frombuffer``: how protocol 5 carries contiguous arrays."""
    if not (_same(order, "C") or _same(order, "F")):
        raise Refused(f"_frombuffer order {_brief(order)} is not 'C' or 'F'")
    return _Placeholder(_from_bytes(buffer, _built_dtype(dtype, "_frombuffer"), shape, order, "_frombuffer array"))


def _scalar(dtype, data):
    """``numpy.core.multiarray.scalar(dtype, bytes)``: one numpy scalar."""
    value = _from_bytes(data, _built_dtype(dtype, "scalar"), (), "C", "scalar")
    return _Placeholder(value[()])


# --------------------------------------------------------------------------- builtins, collections

_PLAIN = frozenset({NoneType, bool, int, float, complex, str, bytes, bytearray, tuple, list, dict, set, frozenset})


class _Builtin:
    """An admitted builtin type: REDUCE may call it with plain data; defaultdict may use it as factory."""

    __slots__ = ("name", "type")

    def __init__(self, name: str):
        self.name, self.type = name, getattr(__import__("builtins"), name)

    def __repr__(self) -> str:
        return f"<builtin {self.name}>"

    def __setstate__(self, state):
        _refuse_build_on_global(self)

    def __call__(self, *args):
        if not all(type(a) in _PLAIN for a in args):
            kinds = ", ".join(type(a).__name__ for a in args)
            raise Refused(f"builtins.{self.name}() called with {kinds}: only plain data may be passed")
        if self.name in ("bytes", "bytearray") and any(type(a) in (int, bool) for a in args):
            raise Refused(f"builtins.{self.name}(n) would allocate n bytes the file does not hold")
        return self.type(*args)


_BUILTINS = {name: _Builtin(name) for name in ("dict", "list", "tuple", "set", "frozenset", "int", "float", "complex",
                                               "str", "bytes", "bytearray", "bool")}
_FACTORIES = {b.type for b in _BUILTINS.values() if b.name not in ("bytes", "bytearray")}


def _defaultdict(factory=None, *rest):
    if rest or not (factory is None or (type(factory) is _Builtin and factory.type in _FACTORIES)):
        raise Refused(f"defaultdict factory {_brief(factory)} is not a builtin container or scalar type")
    return collections.defaultdict(None if factory is None else factory.type)


def _ordered_dict(*args):
    if args and not (len(args) == 1 and type(args[0]) is list):
        raise Refused("OrderedDict called with something other than nothing or a list of pairs")
    return collections.OrderedDict(*args)


def _latin1(text, encoding):
    """``_codecs.encode(str, 'latin1')``: how protocol 2 carries bytes."""
    if type(text) is not str or not (_same(encoding, "latin1") or _same(encoding, "latin-1")):
        raise Refused(f"_codecs.encode({type(text).__name__}, {_brief(encoding)}) is not protocol 2's latin-1 bytes")
    return text.encode("latin-1")


class _Constructor:
    """An admitted global as the pickle sees it: a callable with a name and no address in its repr.

    Calling it calls ``fn`` directly (a static ``__call__`` of a subclass made for it): REDUCE runs this
    once per array, so the extra Python frame of a forwarding ``__call__`` shows in load times.
    """

    __slots__ = ("name",)

    def __new__(cls, name: str, fn):
        made = type(f"_Constructor[{name}]", (cls,), {"__slots__": (), "__call__": staticmethod(fn)})
        return object.__new__(made)

    def __init__(self, name: str, fn):
        self.name = name

    def __repr__(self) -> str:
        return f"<{self.name} constructor>"

    def __setstate__(self, state):
        _refuse_build_on_global(self)


def _refuse_build_on_global(obj):
    """The objects :data:`ADMITTED` hands out are shared by every load: BUILD's slot state would rebind
    their attributes (e.g. a constructor's function) for all later files, so it is refused."""
    raise Refused(f"BUILD applied to the global {_brief(obj)}: a global takes no state")


def _admitted() -> dict[tuple[str, str], object]:
    table: dict[tuple[str, str], object] = {("numpy", "ndarray"): _NDARRAY,
                                            ("numpy", "dtype"): _Constructor("numpy.dtype", _dtype)}
    for core in ("numpy.core", "numpy._core"):  # numpy 1.x writes the first, numpy 2 the second
        table[core + ".multiarray", "_reconstruct"] = _Constructor("_reconstruct", _reconstruct)
        table[core + ".multiarray", "scalar"] = _Constructor("scalar", _scalar)
        table[core + ".numeric", "_frombuffer"] = _Constructor("_frombuffer", _frombuffer)
    table["collections", "defaultdict"] = _Constructor("defaultdict", _defaultdict)
    table["collections", "OrderedDict"] = _Constructor("OrderedDict", _ordered_dict)
    table["_codecs", "encode"] = _Constructor("_codecs.encode", _latin1)
    table.update({("builtins", name): b for name, b in _BUILTINS.items()})
    for (module, old), (_, new) in _compat_pickle.NAME_MAPPING.items():  # protocol 2: __builtin__.long is int
        if module == "__builtin__" and new in _BUILTINS:
            table[module, old] = _BUILTINS[new]
    table.update({("__builtin__", name): b for name, b in _BUILTINS.items()})
    return table


ADMITTED = _admitted()


_REPR = reprlib.Repr()  # bounded work: a crafted state of shared tuples would repr to gigabytes
_REPR.maxlevel, _REPR.maxtuple, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 9, 4, 4, 40, 40


def _brief(value) -> str:
    text = _REPR.repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


# -------------------------------------------------------------------------------------- unpicklers

class _Admitting:
    def find_class(self, module, name):
        try:
            return ADMITTED[module, name]
        except (KeyError, TypeError):
            raise Refused(f"refused to unpickle global {module}.{name}: scenario pickles may hold only builtins and "
                          "numpy arrays, so this file is corrupt or hostile (nothing was run)") from None

    def persistent_load(self, pid):
        raise Refused("refused a persistent id: not a ScenarioNet scenario pickle")


class _CUnpickler(_Admitting, pickle.Unpickler):
    pass


def _refuse_extension(self):
    raise Refused("refused an extension code (EXT opcode): not written by ScenarioNet or numpy")


class _PyUnpickler(_Admitting, pickle._Unpickler):  # type: ignore[name-defined]
    """The pure-Python unpickler, minus EXT opcodes, with memo indices bounded by the file's size."""

    def __init__(self, stream, size: int):
        super().__init__(stream)
        self.max_memo_index = size  # every memoized object took at least one byte of the file

    def _memo_put(self, index: int) -> None:
        if not 0 <= index <= self.max_memo_index:
            raise Refused(f"memo index {index} is more than a {self.max_memo_index}-byte pickle can have stored")
        self.memo[index] = self.stack[-1]

    def load_put(self):
        self._memo_put(int(self.readline()[:-1]))

    def load_binput(self):
        self._memo_put(self.read(1)[0])

    def load_long_binput(self):
        self._memo_put(int.from_bytes(self.read(4), "little"))

    dispatch = dict(pickle._Unpickler.dispatch)  # type: ignore[attr-defined]
    dispatch.update({pickle.PUT[0]: load_put, pickle.BINPUT[0]: load_binput, pickle.LONG_BINPUT[0]: load_long_binput})
    dispatch.update(dict.fromkeys((pickle.EXT1[0], pickle.EXT2[0], pickle.EXT4[0]), _refuse_extension))


def _vm_data() -> int | None:
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmData:"))
    except (OSError, StopIteration, ValueError):
        return None


@contextmanager
def _data_cap(size: int):
    """Cap the process's private memory (RLIMIT_DATA) for the duration of one load; yields False when
    no cap can be set here (then the caller uses the pure-Python engine)."""
    try:
        import resource
    except ImportError:
        yield False
        return
    used = _vm_data() if sys.platform.startswith("linux") else None
    if used is None:
        yield False
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_DATA)
    cap = used + _CAP_BASE + _CAP_PER_BYTE * size
    for limit in (soft, hard):
        if limit != resource.RLIM_INFINITY:
            cap = min(cap, limit)
    resource.setrlimit(resource.RLIMIT_DATA, (cap, hard))
    try:
        yield True
    finally:
        resource.setrlimit(resource.RLIMIT_DATA, (soft, hard))


# ------------------------------------------------------------------------------------------- walk

_ATOMS = frozenset({NoneType, bool, int, float, complex, str, bytes, bytearray})
_DICTS = (dict, collections.defaultdict, collections.OrderedDict)
_PLACEHOLDERS = frozenset({_Placeholder, _Dtype, _Array})
_ON_PATH = object()  # in _resolve's ``done``: this container is being walked (met again = a cycle)


def _resolve(root):
    """``root`` with every placeholder replaced by its value; refuses what is not plain data.

    Lists, tuples and sets whose members are all atoms (a polyline given as a list of floats) are
    checked by one ``issuperset(map(type, ...))`` at C speed instead of member by member; a container
    reached again through the memo is looked up in ``done``, not walked again. ``done`` also marks the
    containers on the current path (``_ON_PATH``), which is how a cycle is found.
    """
    done: dict[int, object] = {}
    atoms_only = _ATOMS.issuperset

    def value(placeholder):
        if placeholder.value is None:
            raise Refused(f"a numpy {placeholder.kind} was never given its state (no BUILD)")
        return placeholder.value

    def fix(obj, depth):
        """The replacement for ``obj`` (itself unless it is a placeholder or a tuple holding one)."""
        t = type(obj)
        if t in _ATOMS:
            return obj
        if t in _PLACEHOLDERS:
            return value(obj)
        key = id(obj)
        prior = done.get(key)
        if prior is not None:
            if prior is _ON_PATH:
                raise Refused("a container contains itself (a cycle): scenario data has none")
            return prior
        if depth > MAX_DEPTH:
            raise Refused(f"containers nest deeper than {MAX_DEPTH} levels")
        done[key] = _ON_PATH
        depth += 1
        out = obj
        if t is dict or t in _DICTS:
            if t is not dict:
                if t is collections.defaultdict and obj.default_factory not in _FACTORIES and obj.default_factory is not None:
                    raise Refused("a defaultdict's factory was replaced by BUILD with something not a builtin type")
                if t is collections.OrderedDict and vars(obj):
                    raise Refused("an OrderedDict was given attributes by BUILD")
            changed = None
            for k, v in obj.items():
                if type(k) not in _ATOMS:
                    fix(k, depth)  # keys are hashable, so never placeholders: checked, not replaced
                tv = type(v)
                if tv in _ATOMS:
                    continue
                if tv in _PLACEHOLDERS:
                    new = value(v)
                elif (new := fix(v, depth)) is v:
                    continue
                if changed is None:
                    changed = [(k, new)]
                else:
                    changed.append((k, new))
            if changed:  # after the loop: no dict changes while it is iterated
                for k, new in changed:
                    obj[k] = new
        elif t is list:
            if not atoms_only(map(type, obj)):
                for i, v in enumerate(obj):
                    tv = type(v)
                    if tv in _PLACEHOLDERS:
                        obj[i] = value(v)
                    elif tv not in _ATOMS and (new := fix(v, depth)) is not v:
                        obj[i] = new
        elif t is tuple:
            if not atoms_only(map(type, obj)):
                items = [fix(v, depth) for v in obj]
                if any(a is not b for a, b in zip(items, obj)):
                    out = tuple(items)
        elif t is set or t is frozenset:
            if not atoms_only(map(type, obj)):
                for v in obj:
                    fix(v, depth)
        else:
            raise Refused(f"the pickle holds {_brief(obj)}, which is not data")
        done[key] = out
        return out

    return fix(root, 0)


# -------------------------------------------------------------------------------------------- load

def load(path: str | os.PathLike, engine: str = "auto"):
    """Load one pickle as described in the module docstring; any failure is an InputError naming it.

    ``engine``: ``"auto"`` (C unpickler under a memory cap where possible), ``"c"`` or ``"python"``.
    """
    try:
        with _gc_paused():
            with open(path, "rb") as stream:
                size = os.fstat(stream.fileno()).st_size
                with _data_cap(size) if engine != "python" else _no_cap() as capped:
                    use_c = engine == "c" or (engine == "auto" and capped and not copyreg._inverted_registry)
                    root = (_CUnpickler(stream) if use_c else _PyUnpickler(stream, size)).load()
            return _resolve(root)
    except Refused as exc:
        raise InputError(path, str(exc)) from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    except MemoryError:
        raise InputError(path, "not a readable pickle: it asks for more memory than its size can justify "
                         "(a hostile length field or memo index)") from None
    except Exception as exc:  # truncated/garbled pickles raise many types (MemoryError under the cap too)
        detail = str(exc) if len(str(exc)) <= 200 else str(exc)[:197] + "..."
        raise InputError(path, f"not a readable pickle ({type(exc).__name__}: {detail})") from None


@contextmanager
def _no_cap():
    yield False


@contextmanager
def _gc_paused():
    """No cyclic garbage collection during one load. A scene pickle makes tens of thousands of
    containers, none of them garbage, and each full collection the allocations set off walks them
    all (and the rest of the heap) again. Garbage a hostile file could make meanwhile is bounded by its
    size like everything else a load allocates (and by the memory cap with the C engine); it is
    collected as usual once the load ends."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
