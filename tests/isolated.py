"""Run reader cases in child processes, so a crash or a hang is a test result instead of a dead pytest.

Many cases share one child (one Python start-up). The child says which case it starts before it runs
it, so when a child dies (signal), hangs (timeout) or leaks an exception that is not a named
``InputError``, the parent knows the case, records it and starts a fresh child at the next one.
Children run under an address-space cap so a memory bomb that gets past a reader fails as a
MemoryError in that child instead of exhausting the machine; each result carries the growth of the
child's peak RSS during that case (Linux: /proc/self/clear_refs).

A case is a dict: ``{"reader": name, "path": file}`` or, for fuzzing, ``{"reader": name, "base": file,
"seed": n, "mode": ..., "out": file}`` (the child derives the damaged bytes from the base file and the
seed with :func:`derive`, writes them to ``out``, reads that and deletes it).
"""

from __future__ import annotations

import json
import os
import queue
import random
import resource
import signal
import subprocess
import sys
import threading

CHILD_ADDRESS_SPACE = 6 << 30  # bytes: far above any reader's need, far below the machine's memory


def mutate(data: bytes, seed: int) -> bytes:
    """Seeded damage: bit flips, byte overwrites, insertions, deletions, duplicated chunks, truncation.

    Positions are drawn near the start more often than uniformly (headers and pickle opcodes live
    there, array payloads fill the rest), and field-like values (0, 0xff.., lengths) are favoured.
    """
    rng = random.Random(seed)
    buf = bytearray(data)

    def pos():
        n = max(len(buf), 1)
        return min(int(rng.paretovariate(1.2)) - 1, n - 1) if rng.random() < 0.5 else rng.randrange(n)

    for _ in range(rng.choice((1, 1, 2, 3, 8))):
        kind = rng.choice(("flip", "flip", "byte", "insert", "delete", "dup", "truncate", "word"))
        if not buf:
            break
        i = pos()
        if kind == "flip":
            buf[i] ^= 1 << rng.randrange(8)
        elif kind == "byte":
            buf[i] = rng.choice((0, 0xFF, 0x7F, 0x80, rng.randrange(256)))
        elif kind == "insert":
            buf[i:i] = bytes(rng.randrange(256) for _ in range(rng.choice((1, 2, 4, 8, 16))))
        elif kind == "delete":
            del buf[i:i + rng.choice((1, 2, 4, 8, 64))]
        elif kind == "dup":
            j = pos()
            buf[i:i] = buf[j:j + rng.choice((4, 16, 256))]
        elif kind == "truncate":
            del buf[i:]
        else:  # a 4- or 8-byte little-endian field overwritten with an extreme value
            width = rng.choice((4, 8))
            value = rng.choice((0, 1, 2**31 - 1, 2**32 - 1, 2**63 - 1, 2**64 - 1, rng.randrange(2**width * 8)))
            buf[i:i + width] = (value % 2 ** (8 * width)).to_bytes(width, "little")
    return bytes(buf)


def derive(base: str, seed: int, mode: str = "bytes") -> bytes:
    """The damaged file of one fuzz case. ``bytes``: :func:`mutate` the whole file. ``record``: mutate
    one TFRecord payload and frame it again with valid CRCs (reaches the protobuf parser). ``member``:
    mutate one tar member and rebuild a valid tar (reaches the PNG, JSON and npz decoders). ``object``:
    replace values inside a (trusted, test-made) scene pickle with odd ones (reaches the scene mapping)."""
    with open(base, "rb") as f:
        data = f.read()
    if mode == "bytes":
        return mutate(data, seed)
    if mode == "record":
        from vgtraj.sources import tfrecord

        payloads = list(tfrecord.iter_records(base))
        i = seed % len(payloads)
        payloads[i] = mutate(payloads[i], seed)
        return b"".join(tfrecord.encode_record(p) for p in payloads)
    if mode == "member":
        import io
        import tarfile

        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            members = [(m, tar.extractfile(m).read()) for m in tar if m.isfile()]
        i = seed % len(members)
        out = io.BytesIO()
        with tarfile.open(fileobj=out, mode="w") as tar:
            for j, (info, body) in enumerate(members):
                body = mutate(body, seed) if j == i else body
                info.size = len(body)
                tar.addfile(info, io.BytesIO(body))
        return out.getvalue()
    if mode == "object":  # a well-formed pickle whose scene holds a wrong value somewhere (the base is ours)
        import pickle

        import numpy as np

        scene = pickle.loads(data)
        rng = random.Random(seed)
        odd = [None, "", "x" * 10, 0, -1, 2**64, 1e308, float("nan"), True, b"raw", [], {}, (), [[1.0, 2.0], [3.0]],
               {"a": [1]}, np.zeros(0), np.zeros((3, 3)), np.array(["a", "b"]), np.ones(5, bool), np.float32(2.5),
               np.zeros((2, 2, 2)), [None] * 3, {"type": "LANE_X"}]
        for _ in range(rng.choice((1, 1, 2, 4))):
            node, key = scene, None
            for _ in range(rng.randrange(1, 6)):  # walk down to a random container
                keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
                if not keys:
                    break
                key = rng.choice(keys)
                if not isinstance(node[key], (dict, list)) or rng.random() < 0.3:
                    break
                node = node[key]
            if key is not None and isinstance(node, (dict, list)):
                node[key] = rng.choice(odd)
        return pickle.dumps(scene, protocol=4)
    raise ValueError(f"unknown mode {mode}")


# --------------------------------------------------------------------------------------------- child

def _read(reader: str, path: str):
    """Read a file the way the CLI does and touch every value (a dangling pointer would be followed)."""
    if reader == "pickle":
        from vgtraj.sources.scenarionet import safe_load_pickle

        return repr(safe_load_pickle(path))
    if reader == "pickle-python":  # the pure-Python engine, used where no memory cap can be set
        from vgtraj.sources import safe_pickle

        return repr(safe_pickle.load(path, engine="python"))
    if reader == "scenarionet":
        from vgtraj.sources.scenarionet import read_scenarionet

        return repr(read_scenarionet(path).summary())
    if reader == "womd":
        from vgtraj.sources.womd import iter_womd

        return repr([s.summary() for s in iter_womd(path)])
    if reader == "shard":
        from vgtraj.shards import iter_clips

        return repr([(c.key, c.frames.shape, sorted(c.truth or {})) for c in iter_clips(path)])
    if reader == "generator":  # what generate / eval --ckpt do with a checkpoint
        import torch

        from vgtraj.training.generate import generator_from_checkpoint

        return repr(generator_from_checkpoint(path, torch.device("cpu"))[1:])
    if reader == "selftest":  # proves the harness: path names what the case does
        import time

        if path == "segfault":
            os.kill(os.getpid(), signal.SIGSEGV)
        if path == "hang":
            time.sleep(600)
        if path == "leak":
            raise KeyError("not an InputError")
        return "ok"
    raise ValueError(f"unknown reader {reader}")


_IMPORTS = {"pickle": ["vgtraj.sources.scenarionet"], "pickle-python": ["vgtraj.sources.safe_pickle"],
            "scenarionet": ["vgtraj.sources.scenarionet"], "womd": ["vgtraj.sources.womd"],
            "shard": ["vgtraj.shards", "webdataset", "cv2"], "generator": ["vgtraj.training.generate"]}


def _peak_rss_kb() -> int:
    with open("/proc/self/status") as f:
        return int(next(line for line in f if line.startswith("VmHWM:")).split()[1])


def _reset_peak_rss() -> int:
    """Reset the kernel's peak-RSS mark (so each case gets its own peak) and return the current RSS."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    return _peak_rss_kb()


def _child() -> None:
    from vgtraj.errors import InputError

    cases = json.load(sys.stdin)
    for reader in {case["reader"] for case in cases}:  # imports are not a case's memory
        for module in _IMPORTS.get(reader, ()):
            __import__(module)
    out = sys.stdout
    for case in cases:
        out.write(json.dumps({"start": case["index"]}) + "\n")
        out.flush()
        path = case.get("path")
        if "base" in case:
            path = case["out"]
            with open(path, "wb") as f:
                f.write(derive(case["base"], case["seed"], case.get("mode", "bytes")))
        before = _reset_peak_rss()
        result = {"index": case["index"]}
        try:
            _read(case["reader"], path)
            result["outcome"] = "ok"
        except InputError as exc:
            result.update(outcome="error", type=type(exc).__name__, message=str(exc))
        except BaseException as exc:  # noqa: BLE001 - anything else is the finding
            result.update(outcome="leak", type=type(exc).__name__, message=str(exc)[:500])
        result["rss_growth_mb"] = (_peak_rss_kb() - before) / 1024
        out.write(json.dumps(result) + "\n")
        out.flush()
        if "base" in case:
            os.unlink(path)


# -------------------------------------------------------------------------------------------- parent

def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_ADDRESS_SPACE, CHILD_ADDRESS_SPACE))


def _pump(stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put(line)
    lines.put(None)


def run_cases(cases: list[dict], timeout_s: float = 30.0) -> list[dict]:
    """One result per case, in order: outcome ``ok`` / ``error`` (InputError) / ``leak`` (any other
    exception) / ``crash`` (killed by a signal, with its name) / ``timeout`` (no result within
    ``timeout_s``, child killed)."""
    cases = [dict(case, index=i) for i, case in enumerate(cases)]
    results: list[dict | None] = [None] * len(cases)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]))
    start = 0
    while start < len(cases):
        proc = subprocess.Popen([sys.executable, "-c", "import isolated; isolated._child()"], env=env,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                preexec_fn=_limit_memory)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=_pump, args=(proc.stdout, lines), daemon=True).start()
        proc.stdin.write(json.dumps(cases[start:]))
        proc.stdin.close()
        current = None
        while True:
            try:
                line = lines.get(timeout=timeout_s)
            except queue.Empty:
                proc.kill()
                proc.wait()
                results[current if current is not None else start] = {"index": current, "outcome": "timeout"}
                break
            if line is None:  # the child ended
                rc = proc.wait()
                if current is None:
                    raise RuntimeError(f"child failed before any case (rc {rc})")
                if results[current] is None:
                    what = f"signal {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}"
                    results[current] = {"index": current, "outcome": "crash", "message": what}
                break
            message = json.loads(line)
            if "start" in message:
                current = message["start"]
            else:
                results[message["index"]] = message
        done = [i for i, r in enumerate(results) if r is not None]
        start = max(done) + 1 if done else len(cases)
    return results  # type: ignore[return-value]


def summary(results: list[dict]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in results:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    return counts
