"""Named presets (YAML) shipped with the package: ``conf/<kind>/<name>.yaml``.

``conf/`` stays at the top of the source tree and is installed as the data package ``vgtraj.conf``
(pyproject.toml maps one onto the other), so a wheel, a plain ``pip install .`` and an editable install
all find the presets through ``importlib.resources``, whatever the working directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from vgtraj.errors import InputError

KINDS = ("raster", "train", "eval", "sumo")


def preset_dir(kind: str) -> Path:
    """The folder holding the ``kind`` presets (``raster``, ``train``, ``eval``, ``sumo``)."""
    if kind not in KINDS:
        raise ValueError(f"preset kind must be one of {KINDS}, got {kind!r}")
    return Path(str(files("vgtraj.conf").joinpath(kind)))


def preset_names(kind: str) -> list[str]:
    return sorted(p.stem for p in preset_dir(kind).glob("*.yaml"))


def preset_file(kind: str, name_or_path: str | Path) -> Path:
    """A preset name (``paper``) or a YAML path -> an existing file.

    A path that does not exist but names a shipped preset the way the source tree does
    (``conf/train/demo.yaml``, as in the README and Makefile) resolves to the installed copy, so those
    commands also work outside a checkout.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = preset_dir(kind)
    if not path.suffix:
        candidate = shipped / f"{path.name}.yaml"
    elif path.parent.name == kind and path.suffix == ".yaml":
        candidate = shipped / path.name
    else:
        candidate = None
    if candidate is not None and candidate.is_file():
        return candidate
    raise InputError(name_or_path, f"no such {kind} preset or YAML file "
                                   f"(shipped presets: {', '.join(preset_names(kind)) or 'none'})")


def config_args(argv: list[str], kind: str) -> list[str]:
    """``argv`` with every ``--config NAME`` / ``--config=NAME`` turned into the preset's file path
    (for LightningCLI, which reads ``--config`` as a path)."""
    out = list(argv)
    for i, arg in enumerate(out):
        if arg.startswith("--config="):
            out[i] = f"--config={preset_file(kind, arg.split('=', 1)[1])}"
        elif i and out[i - 1] == "--config":
            out[i] = str(preset_file(kind, arg))
    return out
