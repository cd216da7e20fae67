"""Turn balancing: oversampling keeps every window and repeats turning ones (shifted starts first, then marked
duplicates), undersampling drops straight ones, and a window's repeats never leave its shard."""

import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from test_build import write_scenes

from vgtraj.cli import main
from vgtraj.errors import VgtrajError
from vgtraj.raster.build import build_dataset
from vgtraj.raster.config import load_raster_config
from vgtraj.raster.windows import Window, balance, place_repeats
from vgtraj.shards import iter_clips

# 2-s clips every 2 s; repeats may start every 0.5 s in between
CFG = load_raster_config("paper", clip_seconds=2.0, stride_seconds=2.0, repeat_shift_seconds=0.5)


def test_oversample_keeps_every_window_and_reaches_the_share():
    turning = np.array([True] * 10 + [False] * 90)
    copies = balance(turning, 0.4, seed=3)
    assert copies.min() == 1  # nothing dropped
    assert (copies[~turning] == 1).all()  # only turning windows repeated
    assert np.repeat(turning, copies).mean() == pytest.approx(0.4, abs=0.005)
    assert copies[turning].max() - copies[turning].min() <= 1  # spread evenly
    # turn-heavy data: straight windows are the ones repeated
    copies = balance(~turning, 0.4, seed=3)
    assert copies.min() == 1 and (copies[~turning] == 1).all()
    assert np.repeat(~turning, copies).mean() == pytest.approx(0.4, abs=0.005)
    # unreachable by repeating (no turning window, or a target of 1): natural mix, all kept once
    assert (balance(np.zeros(20, bool), 0.4) == 1).all() and (balance(turning, 1.0) == 1).all()
    # a cap keeps the share
    copies = balance(turning, 0.4, max_clips=50, seed=3)
    assert copies.sum() == 50 and np.repeat(turning, copies).mean() == pytest.approx(0.4, abs=0.01)
    with pytest.raises(ValueError, match="turn_balance"):
        balance(turning, 0.4, "sideways")


def test_undersample_drops_and_off_keeps_the_natural_mix():
    turning = np.array([True] * 10 + [False] * 90)
    copies = balance(turning, 0.4, "undersample", seed=3)
    assert copies.max() == 1 and copies.sum() == 25 and turning[copies == 1].mean() == pytest.approx(0.4)
    assert (balance(turning, 0.4, "off") == 1).all()
    with pytest.raises(VgtrajError, match="turn_balance"):
        load_raster_config("paper", turn_balance="sideways")


def test_place_repeats_prefers_free_shifted_starts_of_the_same_kind_then_duplicates():
    w = lambda start, turning=True: Window(start, 20, turning, False, 45.0 if turning else 0.0)  # noqa: E731
    windows = [w(0), w(20, False), w(40)]
    shifted = [w(5), w(10), w(15, False), w(25), w(30, False), w(45)]
    reps = place_repeats(windows, [3, 1, 4], shifted)
    assert [len(r) for r in reps] == [2, 0, 3]
    starts = [x.start for r in reps for x, dup in r if not dup]
    assert len(starts) == len(set(starts)) and not set(starts) & {0, 20, 40}  # each free start used once
    assert all(x.turning for r in reps for x, _ in r)  # a turning window is repeated by turning windows
    # window 0 owns 5 and 10 (nearest), window 40 owns 25 and 45, then runs out and duplicates itself
    assert sorted(x.start for x, _ in reps[0]) == [5, 10]
    assert sorted(x.start for x, dup in reps[2] if not dup) == [25, 45]
    assert [(x.start, dup) for x, dup in reps[2] if dup] == [(40, True)]


def _clips(folder):
    out = {}
    for shard in sorted(Path(folder).glob("*.tar")):
        for clip in iter_clips(shard, with_frames=False):
            out[clip.key] = (shard.name, clip.meta)
    return out


def test_oversampled_build_keeps_every_scene_marks_repeats_and_keeps_them_in_one_shard(tmp_path):
    # five straight scenes (2 windows each) and one long turning scene (3 windows, shifted starts in between)
    scenes = write_scenes(tmp_path / "scenes", [(4.0, 0)] * 5 + [(6.0, 270)])
    natural = build_dataset([scenes], tmp_path / "natural", load_raster_config(CFG, turn_balance="off"),
                            clips_per_shard=4, progress=False)
    assert natural["counts"]["turning_fraction"] == pytest.approx(3 / 13, abs=1e-3)
    man = build_dataset([scenes], tmp_path / "over", CFG, clips_per_shard=4, progress=False)
    c = man["counts"]
    assert c["windows"] == 13 and c["windows_turning"] == 3 and c["windows_dropped"] == 0
    assert c["natural_turning_fraction"] == pytest.approx(3 / 13, abs=1e-3)
    assert c["clips"] == 13 + c["repeats"] and c["repeats"] == 4  # 7 turning among 17 = 0.41
    assert c["turning_fraction"] == pytest.approx(7 / 17, abs=1e-3) and c["scenarios_used"] == 6
    clips, base = _clips(tmp_path / "over"), _clips(tmp_path / "natural")
    assert set(base) <= set(clips)  # every natural window is still there
    repeats = {k: v for k, v in clips.items() if v[1]["repeat"]}
    assert len(repeats) == 4 and all(m["turning"] for _, m in repeats.values())
    for key, (shard, meta) in repeats.items():
        source_shard, source = clips[meta["repeat_of"]]
        assert source_shard == shard  # a split by shard never separates a window from its repeats
        assert meta["split_group"] == source["split_group"] == f"{meta['source']}:{meta['scenario_id']}"
        if meta["duplicate"]:
            assert meta["window_start"] == source["window_start"] and key.endswith(f"_r{meta['repeat']}")
        else:
            assert meta["window_start"] != source["window_start"]
    starts = Counter((m["scenario_id"], m["window_start"]) for _, m in clips.values())
    dup = sum(m["duplicate"] for _, m in repeats.values())
    assert sum(n - 1 for n in starts.values()) == dup == c["repeats_duplicate"]
    assert 0 < c["repeats"] - dup  # the long scene had free shifted starts
    # the scenes' clips are not cut across shards when they fit into one
    by_scene = {}
    for shard, meta in clips.values():
        by_scene.setdefault(meta["scenario_id"], set()).add(shard)
    assert all(len(v) == 1 for k, v in by_scene.items() if k != "s05")  # s05 has 7 clips > 4 per shard
    on_disk = json.loads((tmp_path / "over" / "manifest.json").read_text())["counts"]
    assert on_disk["repeats"] == 4 and on_disk["natural_turning_fraction"] == c["natural_turning_fraction"]
    card = (tmp_path / "over" / "DATA_CARD.md").read_text()
    assert f"| turn balance: mode / repeats (duplicates) / windows dropped | oversample / 4 ({dup}) / 0 |" in card
    assert "| turning fraction: natural / target / achieved | 0.2308 / 0.4 / 0.4118 |" in card


def test_cli_undersample_drops_straight_windows_and_says_so(tmp_path, capsys):
    scenes = write_scenes(tmp_path / "scenes", [(4.0, 0)] * 5 + [(6.0, 270)])
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("clip_seconds: 2.0\nstride_seconds: 2.0\nturn_fraction: 0.4\n")
    assert main(["rasterize", str(scenes), "--out", str(tmp_path / "u"), "--config", str(cfg), "--no-progress",
                 "--turn-balance", "undersample"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["turn_balance"] == "undersample" and out["repeats"] == 0
    assert out["windows"] == 13 and out["windows_dropped"] == 13 - out["clips"] and out["clips"] < 13
    assert out["turning_fraction"] == pytest.approx(0.4, abs=0.05)


def test_real_scenes_all_kept_by_default(tmp_path, capsys):
    real = os.environ.get("VGTRAJ_REAL_DATA")
    if not real:
        pytest.skip("VGTRAJ_REAL_DATA is not set (CI sets it to ../shared/realdata)")
    assert main(["rasterize", real, "--out", str(tmp_path / "ds"), "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    man = json.loads((tmp_path / "ds" / "manifest.json").read_text())["counts"]
    assert out["windows_dropped"] == 0 and out["clips"] == out["windows"] + out["repeats"] > out["windows"]
    assert man["scenarios_used"] == man["scenarios"] and out["turning_fraction"] == pytest.approx(0.4, abs=0.05)
