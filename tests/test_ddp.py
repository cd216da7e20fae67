"""Two-process CPU DDP (gloo) through `vgtraj train`: ranks read different shards and stay in sync."""

import json
import os
import subprocess
import sys

import yaml
from test_training_fixtures import make_box_shards, tiny_train_args

from vgtraj.training.generate import load_checkpoint


def test_two_rank_ddp_reads_disjoint_shards_and_keeps_weights_equal(tmp_path):
    shards = make_box_shards(tmp_path / "shards", shards=4, per_shard=2)
    audit = tmp_path / "audit"
    config = tmp_path / "ddp.yaml"
    config.write_text(yaml.safe_dump({"trainer": {"callbacks": [
        {"class_path": "vgtraj.training.callbacks.DataAudit", "init_args": {"out_dir": str(audit)}}]}}))
    args = tiny_train_args(shards, tmp_path / "run", max_steps=3, every=2)
    args = ["--config", str(config), *args, "--trainer.devices", "2",
            "--trainer.strategy", "ddp_find_unused_parameters_true", "--samples.every", "0",
            "--data.num_workers", "1"]  # worker processes must know their rank too
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline"}
    proc = subprocess.run([sys.executable, "-m", "vgtraj.cli", "train", *args], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ranks = [json.loads((audit / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["world"] for r in ranks] == [2, 2] and [r["iterations"] for r in ranks] == [3, 3]
    keys = [set(r["keys"]) for r in ranks]
    assert keys[0] and keys[1] and keys[0].isdisjoint(keys[1])
    shard_sets = [{k.split("_")[0] for k in ks} for ks in keys]
    assert shard_sets[0].isdisjoint(shard_sets[1])
    for net in ("g_checksum", "d_checksum"):  # different data, same weights: gradients were all-reduced
        assert ranks[0][net] == ranks[1][net]
    last = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.ckpt")
    assert last["global_step"] == 3  # the final state, although 3 is not a checkpoint interval
