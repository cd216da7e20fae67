"""Checkpoints passed to `generate` / `eval --ckpt`: torch.load(weights_only=True) refuses foreign
globals, and the hyper-parameters (also from the file) cannot make us build a model the file's
weights do not describe. Every hostile file gives one InputError naming it, read in a child process."""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import sys
import zipfile

import pytest
import torch
from isolated import run_cases
from test_hostile_pickles import GADGETS, P2, STOP

from vgtraj.cli import main
from vgtraj.training.module import build_generator

HPARAMS = {"width_mult": 0.03125, "noise_channels": 8, "raster": {"height": 24, "width": 16}}


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _checkpoint(hparams=HPARAMS, **extra) -> dict:
    G = build_generator(HPARAMS)
    return {"hyper_parameters": hparams, "state_dict": {f"G_ema.{k}": v for k, v in G.state_dict().items()},
            "global_step": 3, **extra}


def _with_data_pkl(body: bytes) -> bytes:
    """A torch zip checkpoint whose pickle is ``body`` (the tensors' records stay as torch wrote them)."""
    buf = io.BytesIO()
    torch.save({"x": torch.zeros(2)}, buf)
    src = zipfile.ZipFile(io.BytesIO(buf.getvalue()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, body if info.filename.endswith("/data.pkl") else src.read(info))
    return out.getvalue()


def _saved(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


@pytest.fixture(scope="module")
def marker(tmp_path_factory):
    return tmp_path_factory.mktemp("marker") / "pwned"


def cases(marker):
    """name -> (make the file's bytes, expected part of the message)."""
    return {
        "os.system inside the checkpoint": (lambda: _saved(_checkpoint(extra=_Payload(marker))),
                                            "not a readable checkpoint: refused global posix.system"),
        "os.system in a legacy (non-zip) pickle": (lambda: pickle.dumps({"x": _Payload(marker)}, protocol=2),
                                                   "not a readable checkpoint: refused global posix.system"),
        "os.system in a protocol-4 legacy pickle": (lambda: pickle.dumps({"x": _Payload(marker)}, protocol=4),
                                                    "not a readable checkpoint: Unsupported operand"),
        "numpy object dtype with flags 0": (lambda: _with_data_pkl(
            P2 + GADGETS["object dtype with flags 0, read by scalar()"] + STOP),
            "not a readable checkpoint: refused global numpy.core.multiarray.scalar"),
        "memo index 2**27": (lambda: _with_data_pkl(P2 + GADGETS["memo index 2**27 (LONG_BINPUT: 2 GiB memo)"] + STOP),
                             "holds no vgtraj VideoGAN"),
        "a pickle of None": (lambda: _with_data_pkl(P2 + b"N" + STOP), "holds no vgtraj VideoGAN"),
        "truncated": (lambda: _saved(_checkpoint())[:5000], "not a readable checkpoint"),
        "state_dict that is a list": (lambda: _saved({"hyper_parameters": HPARAMS, "state_dict": [1, 2]}),
                                      "holds no vgtraj VideoGAN"),
        "hyper-parameters asking for a 1000x wider model": (
            lambda: _saved(_checkpoint(dict(HPARAMS, width_mult=32.0))), "G_ema weights do not fit"),
        "hyper-parameters with a foreign keyword": (
            lambda: _saved(_checkpoint(dict(HPARAMS, generator={"evil": 1}))),
            "hyper-parameters do not describe a vgtraj generator"),
        "a generator option that is not YAML": (  # read as YAML since the CLI stores strings: must not escape
            lambda: _saved(_checkpoint(dict(HPARAMS, generator={"w_dim": "{bad: ["}))),
            "hyper-parameters do not describe a vgtraj generator"),
        "a normalisation the generator does not have": (
            lambda: _saved(_checkpoint(dict(HPARAMS, generator={"synthesis": "batchnorm", "norm": "evil"}))),
            "hyper-parameters do not describe a vgtraj generator"),
        "weights replaced by strings": (lambda: _saved({**_checkpoint(), "state_dict": {
            k: "x" for k in _checkpoint()["state_dict"]}}), "G_ema weights do not fit"),
    }


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory, marker):
    folder = tmp_path_factory.mktemp("ckpts")
    made = cases(marker)
    paths = {}
    for i, (name, (make, _)) in enumerate(made.items()):
        paths[name] = folder / f"evil{i}.ckpt"
        paths[name].write_bytes(make())
    # the checkpoint reader loads, then generation builds the generator: run both in the child
    results = run_cases([{"reader": "generator", "path": str(p)} for p in paths.values()])
    return dict(zip(made, results)), paths, {name: part for name, (_, part) in made.items()}


@pytest.mark.parametrize("name", list(cases("/nonexistent")))
def test_hostile_checkpoint_gives_one_named_error(outcomes, marker, name):
    results, paths, expected = outcomes
    result = results[name]
    assert result["outcome"] == "error" and result["message"].startswith(f"{paths[name]}: "), result
    assert expected[name] in result["message"], result
    assert result["rss_growth_mb"] < 300, result
    assert not marker.exists()


def test_the_payload_is_live_so_the_refusal_is_what_stops_it(outcomes, marker):
    _, paths, _ = outcomes
    path = paths["os.system inside the checkpoint"]
    code = f"import torch; torch.load({str(path)!r}, weights_only=False)"
    subprocess.run([sys.executable, "-c", code], check=False, capture_output=True)
    assert marker.exists()  # a plain torch.load runs it
    marker.unlink()


def test_generate_cli_prints_one_line_for_a_hostile_checkpoint(outcomes, marker, capsys, tmp_path):
    _, paths, _ = outcomes
    rc = main(["generate", "--ckpt", str(paths["os.system inside the checkpoint"]), "--num", "1", "--seconds", "1",
               "--out", str(tmp_path / "g"), "--device", "cpu"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "not a readable checkpoint" in err[0] and not marker.exists()
    assert not (tmp_path / "g").exists() or not any((tmp_path / "g").iterdir())


def test_an_honest_small_checkpoint_loads(tmp_path):
    from vgtraj.training.generate import generator_from_checkpoint

    path = tmp_path / "ok.ckpt"
    torch.save(_checkpoint(), path)
    G, hparams, info = generator_from_checkpoint(path, torch.device("cpu"))
    assert info["iteration"] == 3 and hparams == HPARAMS and not G.training
