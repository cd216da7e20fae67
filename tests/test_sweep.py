"""Sweep files: W&B format expanded locally, trial commands as an agent would run them, the local runner."""

import csv
import json
import textwrap
from pathlib import Path

import pytest
import yaml

from vgtraj.errors import InputError
from vgtraj.metrics.sweep import (
    expand_trials,
    load_sweep,
    parse_trial_args,
    run_sweep,
    trial_command,
    trial_name,
    trial_steps,
)

SWEEP = Path(__file__).resolve().parents[1] / "sweeps" / "raster_scale.yaml"


def test_raster_scale_sweep_expands_to_one_trial_per_scale():
    sweep = load_sweep(SWEEP)
    trials = expand_trials(sweep)
    assert [t["raster_config"] for t in trials] == [f"conf/raster/scale_{s}.yaml" for s in (3, 4, 5, 6, 8)]
    assert all(Path(SWEEP.parents[1] / t["raster_config"]).is_file() for t in trials)  # the presets exist
    assert {t["train_config"] for t in trials} == {"conf/train/demo.yaml"}
    assert len(expand_trials(sweep, max_trials=2)) == 2
    assert trial_name(2, trials[2], ["raster_config"]) == "02-scale_5"
    assert trial_name(0, {"ppm": 4.5, "s": "a/b"}, ["ppm", "s"]) == "00-4.5-a_b"  # no stem of a number
    assert sweep["metric"]["name"] == "eval/mean_jsd" and "${args}" in sweep["command"]


def test_trial_command_is_what_a_wandb_agent_runs_and_parses_back():
    sweep = load_sweep(SWEEP)
    params = expand_trials(sweep)[2]
    cmd = trial_command(sweep, params)
    assert cmd[0].endswith("vgtraj") and cmd[1] == "sweep-trial"
    assert "--raster_config=conf/raster/scale_5.yaml" in cmd and "--num=16" in cmd
    assert parse_trial_args(cmd[2:]) == params
    steps = trial_steps(params, Path("runs/x"))
    assert steps[0][1:3] == ["rasterize", "runs/demo/scenes"] and "conf/raster/scale_5.yaml" in steps[0]
    assert steps[1][1] == "train" and "runs/x/shards" in steps[1]


def test_random_search_draws_within_the_ranges_reproducibly(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "method": "random",
                "parameters": {
                    "ppm": {"min": 3.0, "max": 8.0},
                    "steps": {"min": 10, "max": 20},
                    "preset": {"values": ["a", "b"]},
                    "lr": {"distribution": "log_uniform_values", "min": 1e-4, "max": 1e-2},
                },
            }
        )
    )
    sweep = load_sweep(path)
    trials = expand_trials(sweep, max_trials=6, seed=1)
    assert len(trials) == 6 and trials == expand_trials(sweep, max_trials=6, seed=1)
    for t in trials:
        assert 3.0 <= t["ppm"] <= 8.0 and isinstance(t["steps"], int) and 10 <= t["steps"] <= 20
        assert t["preset"] in ("a", "b") and 1e-4 <= t["lr"] <= 1e-2


def test_bayes_and_malformed_sweeps_are_named_errors(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_text("method: bayes\nparameters: {x: {values: [1, 2]}}\n")
    with pytest.raises(InputError, match="b.yaml.*W&B server"):
        load_sweep(path)
    path.write_text("method: grid\n")
    with pytest.raises(InputError, match="parameters"):
        load_sweep(path)


def test_dry_run_lists_trials_and_runs_nothing(tmp_path, capsys):
    rows = run_sweep(SWEEP, out=tmp_path / "s", dry_run=True)
    assert len(rows) == 5 and not (tmp_path / "s").exists()
    printed = capsys.readouterr().out
    assert printed.count("sweep-trial --raster_config=") == 5 and "rasterize" in printed


def test_local_runner_runs_trials_offline_in_one_group_and_compares_them(tmp_path):
    program = tmp_path / "trial.py"
    program.write_text(
        textwrap.dedent("""
        import json, os, sys
        from pathlib import Path
        args = dict(a[2:].split("=", 1) for a in sys.argv[1:])
        out = Path(os.environ["VGTRAJ_TRIAL_DIR"]) / "eval"
        out.mkdir(parents=True)
        ppm = float(args["ppm"])
        metrics = {"mean_jsd": 1 / ppm, "mean_jsd_floor": 0.01, "features": {"sizes": {"jsd": ppm / 10}},
                   "env": [os.environ["WANDB_MODE"], os.environ["WANDB_RUN_GROUP"]],
                   "config_hash": args.get("hash", "h1"), "feature_version": 2}
        (out / "metrics.json").write_text(json.dumps(metrics))
        sys.exit(3 if ppm == 6 else 0)
    """)
    )
    path = tmp_path / "local.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "name": "t",
                "method": "grid",
                "command": ["${interpreter}", str(program), "${args}"],
                "parameters": {"ppm": {"values": [4, 5, 6]}, "fixed": {"value": "x"}},
            }
        )
    )
    rows = run_sweep(path, out=tmp_path / "out")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed (exit 3)"]
    env = json.loads((tmp_path / "out" / "00-4" / "eval" / "metrics.json").read_text())["env"]
    assert env == ["offline", "sweep-t"]
    with open(tmp_path / "out" / "sweep_results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [float(r["mean_jsd"]) for r in table] == pytest.approx([0.25, 0.2, 1 / 6])
    assert table[1]["sizes_jsd"] == "0.5" and "fixed" not in table[0]
    assert (tmp_path / "out" / "sweep.png").stat().st_size > 0
    assert "| 01-5 | 5 | ok |" in (tmp_path / "out" / "sweep_results.md").read_text()


def test_trials_evaluated_with_different_configs_get_no_comparison_figure(tmp_path, capsys):
    program = tmp_path / "trial.py"
    program.write_text(textwrap.dedent("""
        import json, os, sys
        from pathlib import Path
        args = dict(a[2:].split("=", 1) for a in sys.argv[1:])
        out = Path(os.environ["VGTRAJ_TRIAL_DIR"]) / "eval"
        out.mkdir(parents=True)
        metrics = {"mean_jsd": 0.3, "features": {}, "config_hash": args["hash"], "feature_version": 2}
        (out / "metrics.json").write_text(json.dumps(metrics))
    """))
    path = tmp_path / "mixed.yaml"
    path.write_text(yaml.safe_dump({"name": "m", "method": "grid", "command": ["${interpreter}", str(program), "${args}"],
                                    "parameters": {"hash": {"values": ["aaa", "bbb"]}}}))
    run_sweep(path, out=tmp_path / "out")
    assert "2 different evaluation configs" in capsys.readouterr().out
    assert not (tmp_path / "out" / "sweep.png").exists()
    assert "aaa" in (tmp_path / "out" / "sweep_results.csv").read_text()
