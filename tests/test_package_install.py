"""The presets ship with the package: a wheel installed into a fresh venv finds them from any folder.

The venv is fresh (``venv --without-pip``, vgtraj installed from the wheel, no source tree on its path);
only the third-party dependencies are borrowed from the test's own environment through a ``.pth`` line
(no download; ~7 s in all), so what is tested is exactly what the wheel carries.
"""

import os
import pickle
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import tomllib
import yaml
from test_raster import make_scene

from vgtraj.presets import config_args, preset_dir, preset_file
from vgtraj.sources import scenario_to_scenarionet_dict

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package_and_preset_folder():
    """The package list is explicit (conf/ maps onto vgtraj.conf), so a new subpackage must be added to it."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    code = {".".join(p.relative_to(ROOT).parent.parts) for p in (ROOT / "vgtraj").rglob("__init__.py")}
    data = {f"vgtraj.conf.{d.name}" for d in (ROOT / "conf").iterdir() if d.is_dir() and list(d.glob("*.yaml"))}
    assert set(setup["packages"]) == code | {"vgtraj.conf"} | data
    assert setup["package-dir"] == {"vgtraj.conf": "conf"}
    assert all(setup["package-data"][name] == ["*.yaml"] for name in data)


def test_presets_resolve_by_name_by_checkout_path_and_by_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the checkout: conf/train/demo.yaml does not exist here
    assert preset_file("train", "demo") == preset_dir("train") / "demo.yaml"
    assert preset_file("train", "conf/train/demo.yaml") == preset_dir("train") / "demo.yaml"
    own = tmp_path / "mine.yaml"
    own.write_text("x: 1\n")
    assert preset_file("raster", own) == own
    assert config_args(["--config", "cpu_smoke", "--config=demo", "--x", "1"], "train") == [
        "--config", str(preset_dir("train") / "cpu_smoke.yaml"), f"--config={preset_dir('train') / 'demo.yaml'}",
        "--x", "1"]
    from vgtraj.errors import InputError

    with pytest.raises(InputError, match="shipped presets: .*paper"):
        preset_file("raster", "no_such_preset")
    with pytest.raises(InputError, match="no such train preset"):
        preset_file("train", "elsewhere/demo.yaml")


def test_wheel_in_a_fresh_venv_runs_rasterize_and_train_presets(tmp_path):
    # build the wheel from a copy of the tree, so the checkout gets no build/ or egg-info
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "vgtraj", src / "vgtraj", ignore=ignore)
    shutil.copytree(ROOT / "conf", src / "conf", ignore=ignore)
    run = lambda *cmd, **kw: subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)  # noqa: E731
    built = run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                str(tmp_path / "dist"), str(src))
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("vgtraj-*.whl")

    venv = tmp_path / "venv"
    assert run(sys.executable, "-m", "venv", "--without-pip", str(venv)).returncode == 0
    py = venv / "bin" / "python"
    site = Path(run(str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").stdout.strip())
    (site / "borrowed_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    installed = run(sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q",
                    str(wheel))
    assert installed.returncode == 0, installed.stderr[-2000:]

    outside = tmp_path / "elsewhere"
    scenes = outside / "scenes"
    scenes.mkdir(parents=True)
    with open(scenes / "sd_test_a.pkl", "wb") as f:
        pickle.dump(scenario_to_scenarionet_dict(make_scene(seconds=3.0, turn_deg=60, sid="a")), f)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["WANDB_MODE"] = "offline"
    vgtraj = str(venv / "bin" / "vgtraj")
    where = run(str(py), "-c", "import vgtraj, vgtraj.presets as p; print(vgtraj.__file__); print(p.preset_dir('raster'))",
                cwd=outside, env=env)
    assert where.returncode == 0, where.stderr[-2000:]
    assert all(line.startswith(str(site)) for line in where.stdout.split())  # the wheel's copy, not the checkout

    done = run(vgtraj, "rasterize", str(scenes), "--config", "paper", "--out", "ds", "--no-progress",
               cwd=outside, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (outside / "ds" / "manifest.json").is_file() and list((outside / "ds").glob("clips-*.tar"))

    printed = run(vgtraj, "train", "--config", "cpu_smoke", "--print_config", cwd=outside, env=env)
    assert printed.returncode == 0, printed.stderr[-2000:]
    resolved = yaml.safe_load(printed.stdout)
    shipped = yaml.safe_load((ROOT / "conf" / "train" / "cpu_smoke.yaml").read_text())
    assert resolved["trainer"]["max_steps"] == shipped["trainer"]["max_steps"]
    assert resolved["data"]["clip_frames"] == shipped["data"]["clip_frames"]
