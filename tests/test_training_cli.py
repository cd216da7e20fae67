"""The shipped presets parse, `vgtraj train --config cpu_smoke` runs end to end, `vgtraj bench train` reports."""

import csv
import json
from pathlib import Path

import pytest
import yaml
from test_training_fixtures import make_box_shards

from vgtraj.cli import main
from vgtraj.training.cli import run_train

PRESETS = sorted((Path(__file__).parents[1] / "conf" / "train").glob("*.yaml"))


def test_presets_exist():
    assert {p.stem for p in PRESETS} >= {"cpu_smoke", "demo", "paper", "paper_4gpu", "paper_multinode"}


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.stem)
def test_preset_parses_and_says_what_it_trains(preset, capsys):
    with pytest.raises(SystemExit) as exit_info:
        run_train(["--config", str(preset), "--print_config"])
    assert exit_info.value.code == 0
    resolved = yaml.safe_load(capsys.readouterr().out)
    raw = yaml.safe_load(preset.read_text())
    assert resolved["trainer"]["max_steps"] == raw["trainer"]["max_steps"]
    assert resolved["data"]["clip_frames"] == raw["data"]["clip_frames"]
    assert "train_frames" not in resolved["model"] and "raster" not in resolved["model"]  # linked from data
    if preset.stem.startswith("paper"):
        assert resolved["model"]["width_mult"] == 1.0 and raw["trainer"]["max_steps"] == 100_000
        batch = raw["data"]["batch_size"] * raw["trainer"].get("devices", 1) * raw["trainer"].get("num_nodes", 1)
        assert batch == 8  # the paper's total batch


def test_cpu_smoke_through_the_cli_writes_checkpoint_and_offline_wandb(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    shards = make_box_shards(tmp_path / "shards", shards=1, per_shard=3, num_frames=20)
    preset = Path(__file__).parents[1] / "conf" / "train" / "cpu_smoke.yaml"
    root = tmp_path / "run"
    assert main(["train", "--config", str(preset), "--data.shards", str(shards), "--trainer.max_steps", "2",
                 "--trainer.default_root_dir", str(root), "--trainer.enable_progress_bar", "false"]) == 0
    assert (root / "checkpoints" / "last.ckpt").is_file()
    assert list((root / "wandb").glob("offline-run-*"))  # offline run under the run folder
    assert list((root / "samples").glob("iter-*.gif"))
    # resuming continues the same W&B run and appends to the plain metrics file
    assert main(["train", "--config", str(preset), "--data.shards", str(shards), "--trainer.max_steps", "3",
                 "--trainer.default_root_dir", str(root), "--trainer.enable_progress_bar", "false",
                 "--ckpt_path", str(root / "checkpoints" / "last.ckpt")]) == 0
    runs = sorted((root / "wandb").glob("offline-run-*"))
    run_id = (root / "wandb" / "run_id").read_text().strip()
    # compare the run ids W&B recorded (run-<id>.wandb), not folder names: two runs started in the same
    # second get one folder name, and W&B appends "-1" to the second
    logged_ids = [f.stem.removeprefix("run-") for r in runs for f in r.glob("run-*.wandb")]
    assert len(runs) == 2 and logged_ids == [run_id, run_id]
    rows = list(csv.DictReader((root / "metrics.csv").open()))
    assert [float(r["progress/iteration"]) for r in rows if r.get("loss/G")] == [1.0, 2.0, 3.0]


def test_bench_train_reports_clips_per_second(capsys):
    preset = Path(__file__).parents[1] / "conf" / "train" / "cpu_smoke.yaml"
    assert main(["bench", "train", "--config", str(preset), "--height", "24", "--width", "16", "--steps", "2",
                 "--warmup", "1", "--device", "cpu"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["clips_per_s"] > 0 and out["iterations_timed"] == 2 and out["frames"] == 16 and out["negatives_per_batch"] == 0
    # the demo's agent negatives are timed too: D also scores erased copies of two in three windows
    assert main(["bench", "train", "--config", "demo", "--height", "24", "--width", "16", "--steps", "2",
                 "--warmup", "1", "--device", "cpu", "--batch", "6"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["negatives_per_batch"] == 4 and out["batch"] == 6
