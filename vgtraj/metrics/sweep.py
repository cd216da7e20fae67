"""W&B sweep files, run locally: expand grid/random, run the trials offline in one group, compare them.

The sweep file is the ordinary W&B format (``program``/``command`` with ``${args}``, ``method``,
``parameters``), so ``wandb sweep`` + ``wandb agent`` run it unchanged where a server is reachable. The
offline runner substitutes the same macros itself (``${args}`` -> ``--key=value``), so each trial runs
exactly the command an agent would run: ``vgtraj sweep-trial --raster_config=... --scenes=...``.

A trial (:func:`run_trial`) = rasterize the scenes with one raster preset -> train -> generate -> eval;
finished steps are skipped on rerun (rasterized shards, a DONE marker after training).
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import math
import os
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from vgtraj.errors import InputError, VgtrajError
from vgtraj.fileio import atomic_path
from vgtraj.metrics.scene_stats import FEATURES

log = logging.getLogger(__name__)
STRIP_ENV = ("WANDB_SWEEP_ID", "WANDB_RUN_ID", "WANDB_SWEEP_PARAM_PATH", "WANDB_RESUME")


def load_sweep(path) -> dict:
    try:
        sweep = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read the sweep file: {exc}") from None
    if (
        not isinstance(sweep, dict)
        or not isinstance(sweep.get("parameters"), dict)
        or not sweep["parameters"]
    ):
        raise InputError(path, "a sweep file needs a non-empty 'parameters:' mapping")
    if sweep.get("method", "grid") not in ("grid", "random"):
        raise InputError(
            path, f"method {sweep.get('method')!r} needs the W&B server; offline supports grid and random"
        )
    return sweep


def _sample(name: str, spec: dict, rng: np.random.Generator):
    """One draw from a W&B parameter spec (values / value / min-max distributions)."""
    if "value" in spec:
        return spec["value"]
    if "values" in spec:
        p = spec.get("probabilities")
        return spec["values"][rng.choice(len(spec["values"]), p=p)]
    lo, hi = spec.get("min"), spec.get("max")
    dist = spec.get("distribution") or (
        "int_uniform" if isinstance(lo, int) and isinstance(hi, int) else "uniform"
    )
    if dist == "int_uniform":
        return int(rng.integers(lo, hi + 1))
    if dist == "uniform":
        return float(rng.uniform(lo, hi))
    if dist == "log_uniform_values":
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if dist == "q_uniform":
        return float(round(rng.uniform(lo, hi) / spec.get("q", 1)) * spec.get("q", 1))
    raise VgtrajError(f"parameter {name}: distribution {dist!r} is not supported offline")


def expand_trials(sweep: dict, max_trials: int | None = None, seed: int = 0) -> list[dict]:
    """The parameter sets of every trial, in order (grid: cartesian product; random: ``max_trials`` draws)."""
    params = sweep["parameters"]
    if sweep.get("method", "grid") == "grid":
        names = list(params)
        choices = []
        for name in names:
            spec = params[name]
            if "value" in spec:
                choices.append([spec["value"]])
            elif "values" in spec:
                choices.append(list(spec["values"]))
            else:
                raise VgtrajError(f"grid search needs 'value' or 'values' for parameter {name}, got {spec}")
        trials = [dict(zip(names, combo)) for combo in itertools.product(*choices)]
        return trials[:max_trials] if max_trials else trials
    count = max_trials or sweep.get("run_cap")
    if not count:
        raise VgtrajError("random search needs --max-trials N (or run_cap in the sweep file)")
    rng = np.random.default_rng(seed)
    return [{name: _sample(name, spec, rng) for name, spec in params.items()} for _ in range(int(count))]


def trial_command(sweep: dict, params: dict) -> list[str]:
    """The sweep file's ``command`` with W&B's macros substituted, as an agent would run it."""
    args = [f"--{k}={v}" for k, v in params.items()]
    program = str(sweep.get("program", "vgtraj"))
    command = sweep.get("command") or ["${env}", "${interpreter}", "${program}", "${args}"]
    out = []
    for part in command:
        part = str(part)
        if part == "${args}":
            out.extend(args)
        elif part == "${args_no_hyphens}":
            out.extend(a[2:] for a in args)
        elif part == "${args_json}":
            out.append(json.dumps(params))
        elif part == "${env}":
            continue  # /usr/bin/env: only matters for shebang-less programs
        elif part == "${interpreter}":
            out.append(sys.executable)
        else:
            out.append(part.replace("${program}", program))
    if out and out[0] == "vgtraj":
        out[0] = _vgtraj()
    return out


def _vgtraj() -> str:
    """This environment's entry point (a trial must not pick up another install from PATH)."""
    local = Path(sys.executable).with_name("vgtraj")
    return str(local) if local.exists() else "vgtraj"


def varying(trials: list[dict]) -> list[str]:
    return (
        [k for k in trials[0] if len({json.dumps(t[k], default=str) for t in trials}) > 1] if trials else []
    )


def trial_name(index: int, params: dict, keys: list[str]) -> str:
    from vgtraj.report.plots import short_label

    label = "-".join(short_label(params[k]) for k in keys).replace("/", "_")[:60]
    return f"{index:02d}-{label}" if label else f"{index:02d}"


def run_sweep(
    path, out=None, max_trials: int | None = None, dry_run: bool = False, seed: int = 0
) -> list[dict]:
    """Run every trial one after another (W&B offline, shared group); write the comparison."""
    sweep = load_sweep(path)
    trials = expand_trials(sweep, max_trials, seed)
    keys = varying(expand_trials(sweep) if sweep.get("method", "grid") == "grid" else trials)
    name = str(sweep.get("name") or Path(path).stem)
    out = Path(out or Path("runs/sweeps") / name)
    rows = []
    for i, params in enumerate(trials):
        tname = trial_name(i, params, keys)
        cmd = trial_command(sweep, params)
        print(f"trial {tname}: {shlex.join(cmd)}")
        rows.append({"trial": tname, **params, "dir": str(out / tname), "command": cmd})
    if dry_run:
        for params in trials[:1]:
            print("each trial runs:")
            for step in trial_steps(params, out / rows[0]["trial"]):
                print("  " + shlex.join(step))
            print(
                f"  then in-process: generate {params.get('num', 16)} clips from the last checkpoint, "
                "extract and eval against the trial's shards (W&B offline, group sweep-<name>)"
            )
        return rows
    group = f"sweep-{name}"
    for row in tqdm(rows, desc=f"sweep {name}", unit="trial"):
        env = {k: v for k, v in os.environ.items() if k not in STRIP_ENV}
        env.update(
            WANDB_MODE=env.get("WANDB_MODE") if env.get("WANDB_MODE") == "disabled" else "offline",
            WANDB_RUN_GROUP=group,
            VGTRAJ_TRIAL_DIR=row["dir"],
            VGTRAJ_TRIAL_NAME=row["trial"],
        )
        rc = subprocess.run(row["command"], env=env).returncode
        row["status"] = "ok" if rc == 0 else f"failed (exit {rc})"
        row.update(_trial_scores(Path(row["dir"]) / "eval" / "metrics.json"))
    write_comparison(rows, keys, out)
    return rows


def _trial_scores(metrics_path: Path) -> dict:
    if not metrics_path.is_file():
        return {}
    result = json.loads(metrics_path.read_text())
    scores = {"mean_jsd": result.get("mean_jsd"), "mean_jsd_floor": result.get("mean_jsd_floor"),
              "features_above_floor": result.get("features_above_floor"),
              "config_hash": result.get("config_hash"), "feature_version": result.get("feature_version")}
    for feature in FEATURES:
        f = result.get("features", {}).get(feature, {})
        scores[f"{feature}_jsd"] = f.get("jsd")
        scores[f"{feature}_jsd_floor"] = f.get("jsd_floor")
    scores["collision_rate"] = result.get("safety", {}).get("generated", {}).get("collision_rate")
    return scores


def write_comparison(rows: list[dict], keys: list[str], out: Path) -> dict[str, Path]:
    """sweep_results.csv / .md (one row per trial) and sweep.png / .svg (JSD against the first varying key)."""
    from vgtraj.report.plots import sweep_figure

    out.mkdir(parents=True, exist_ok=True)
    cols = [
        "trial",
        *keys,
        "status",
        "mean_jsd",
        "mean_jsd_floor",
        "features_above_floor",
        "collision_rate",
        *(f"{f}_jsd" for f in FEATURES),
        "config_hash",
    ]
    table = [{c: r.get(c) for c in cols} for r in rows]
    csv_path, md_path = out / "sweep_results.csv", out / "sweep_results.md"
    with atomic_path(csv_path) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=cols)
        writer.writeheader()
        writer.writerows(table)

    def cell(v):
        return "–" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))

    md = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    md += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in table]
    md_path.write_text("\n".join(md) + "\n")
    paths = {"csv": csv_path, "md": md_path}
    versions = {(r.get("config_hash"), r.get("feature_version")) for r in rows if r.get("config_hash")}
    if len(versions) > 1:  # trials evaluated with different configs: their numbers are not comparable
        print(f"sweep results: {md_path} (no comparison figure: the trials used {len(versions)} different "
              "evaluation configs, see the config_hash column)")
        return paths
    if keys:
        paths.update(sweep_figure(rows, keys[0], FEATURES, out / "sweep"))
    print(f"sweep results: {md_path}")
    return paths


def parse_trial_args(extra: list[str]) -> dict:
    """``--key=value`` (or ``--key value``) arguments -> dict, values parsed as YAML scalars."""
    params, i = {}, 0
    while i < len(extra):
        arg = extra[i]
        if not arg.startswith("--"):
            raise VgtrajError(f"sweep-trial: expected --key=value, got {arg!r}")
        if "=" in arg:
            key, value = arg[2:].split("=", 1)
        else:
            key, value = arg[2:], extra[i + 1] if i + 1 < len(extra) else ""
            i += 1
        params[key] = yaml.safe_load(value) if value != "" else ""
        i += 1
    return params


def trial_steps(params: dict, trial_dir: Path) -> list[list[str]]:
    """The subprocess commands of one trial (eval runs in-process, into the trial's W&B run)."""
    for key in ("raster_config", "scenes"):
        if key not in params:
            raise VgtrajError(f"sweep-trial needs --{key}=... (see sweeps/raster_scale.yaml)")
    vg = _vgtraj()
    shards, train = trial_dir / "shards", trial_dir / "train"
    return [
        [
            vg,
            "rasterize",
            str(params["scenes"]),
            "--out",
            str(shards),
            "--config",
            str(params["raster_config"]),
        ],
        [
            vg,
            "train",
            "--config",
            str(params.get("train_config", "conf/train/demo.yaml")),
            "--data.shards",
            str(shards),
            "--trainer.default_root_dir",
            str(train),
            *shlex.split(str(params.get("train_args") or "")),
        ],
    ]


def run_trial(params: dict) -> dict:
    """Rasterize -> train -> generate -> eval for one parameter set; returns the eval metrics."""
    import wandb

    from vgtraj.metrics.evaluate import evaluate

    name = os.environ.get("VGTRAJ_TRIAL_NAME") or Path(str(params.get("raster_config", "trial"))).stem
    trial_dir = Path(os.environ.get("VGTRAJ_TRIAL_DIR") or Path(str(params.get("out", "runs/sweeps"))) / name)
    trial_dir.mkdir(parents=True, exist_ok=True)
    rasterize, train = trial_steps(params, trial_dir)
    child_env = {k: v for k, v in os.environ.items() if k not in STRIP_ENV}
    if not any((trial_dir / "shards").glob("*.tar")):
        _check(subprocess.run(rasterize, env=child_env), "rasterize")
    done = trial_dir / "train" / "DONE"
    if not done.exists():
        _check(subprocess.run(train, env=child_env), "train")
        done.touch()
    ckpt = _latest_checkpoint(trial_dir / "train")
    run = wandb.init(
        project=os.environ.get("WANDB_PROJECT", "vgtraj"),
        job_type="sweep-trial",
        name=name,
        group=os.environ.get("WANDB_RUN_GROUP"),
        config=params,
        dir=str(trial_dir),
        mode=os.environ.get("WANDB_MODE", "offline"),
    )
    try:
        result = evaluate(
            trial_dir / "shards",
            trial_dir / "eval",
            ckpt=str(ckpt),
            num=int(params.get("num", 16)),
            seconds=params.get("seconds"),
            seed=int(params.get("seed", 0)),
            wandb_run=run,
            title=f"sweep trial {name}",
        )
    finally:
        run.finish()
    print(f"trial {name}: mean JSD {result['mean_jsd']} (floor {result['mean_jsd_floor']})")
    return result


def _check(proc: subprocess.CompletedProcess, step: str) -> None:
    if proc.returncode != 0:
        raise VgtrajError(
            f"sweep trial step '{step}' failed with exit code {proc.returncode} (see its output above)"
        )


def _latest_checkpoint(train_dir: Path) -> Path:
    last = sorted(train_dir.rglob("last.ckpt")) or sorted(
        train_dir.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime
    )
    if not last:
        raise VgtrajError(f"training wrote no checkpoint under {train_dir}")
    return last[-1]
