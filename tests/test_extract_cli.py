"""`vgtraj extract`, `vgtraj roundtrip` and `vgtraj bench extract` end to end through the CLI."""

import json

import numpy as np
import webdataset as wds

from vgtraj.cli import main
from vgtraj.extract import read_tables
from vgtraj.extract.synth import traffic_clips
from vgtraj.shards import write_shard
from vgtraj.shards.writer import clip_to_sample


def test_extract_writes_tables_and_counts(tmp_path, capsys):
    clips = traffic_clips(2, num_frames=30)
    write_shard(tmp_path / "s-000.tar", clips)
    with open(tmp_path / "s-001.tar", "wb") as stream, wds.TarWriter(stream) as sink:  # one clip is damaged
        bad = clip_to_sample(clips[0])
        bad["__key__"], bad["frames.png"] = "broken", b"not a png"
        sink.write(bad)
        good = clip_to_sample(clips[1])
        good["__key__"] = "after_broken"
        sink.write(good)
    out = tmp_path / "tables"
    assert main(["extract", str(tmp_path / "s-000.tar"), str(tmp_path / "s-001.tar"), "--out", str(out),
                 "--workers", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["clips"] == 3 and summary["skipped"] == 1 and summary["frames"] == 90
    assert "broken" in summary["errors"][0]
    assert summary["ego"] == 90 and summary["light"] > 0 and summary["agent"] > 90
    tracks, lights = read_tables(out)
    assert len(tracks["frame"]) == summary["detections"]
    assert set(np.unique(tracks["clip"])) == {clips[0].key, clips[1].key, "after_broken"}
    assert set(np.unique(tracks["category"])) <= {"ego", "agent", "light", "unknown"}
    assert (tracks["track_id"][tracks["category"] == "ego"] == 0).all()
    assert np.isfinite(lights["ego_speed"]).mean() > 0.8 and not list(out.glob("*.tmp"))


def test_extract_reports_missing_input_in_one_line(tmp_path, capsys):
    assert main(["extract", str(tmp_path / "nothing.tar"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vgtraj extract: error:") and "nothing.tar" in err and "\n" not in err


def test_roundtrip_help_states_gate_and_border_rule(capsys):
    try:
        main(["roundtrip", "--help"])
    except SystemExit:
        pass
    text = capsys.readouterr().out
    assert "--gate" in text and "clipped to the frame" in text and "metres" in text and "--min-visible" in text


def test_bench_extract_prints_json(tmp_path, capsys):
    write_shard(tmp_path / "b.tar", traffic_clips(1, num_frames=20))
    assert main(["bench", "extract", "--shards", str(tmp_path / "b.tar"), "--runs", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames_per_s"] > 0 and result["frames"] == 20 and len(result["runs_frames_per_s"]) == 2


def test_roundtrip_json_line_on_a_real_scene(real_data, capsys):
    scene = sorted(real_data.glob("waymo_*.pkl"))[:1] or sorted(real_data.iterdir())[:1]
    assert main(["roundtrip", str(scene[0]), "--json", "--lights-every", "15"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    result = json.loads(line)
    keys = {"clips", "frames", "gt_objects", "precision", "recall", "mota", "idf1", "id_switches", "pos_rmse_m",
            "size_rel_err", "speed_rmse_mps", "accel_rmse_mps2", "light_state_acc", "by_type", "scored_fraction",
            "ego_speed_rmse_mps", "by_visibility"}
    assert keys <= set(result) and result["clips"] == 1
    assert set(result["by_type"]) == {"vehicle", "pedestrian", "cyclist", "ego"}
    assert set(result["by_visibility"]) == {"full", "ge_50", "lt_50"}
    assert result["lights_added"] == {"every_m": 15.0} and result["light_state_acc"] is not None
    assert {"precision", "recall", "mota", "pos_rmse_m"} <= set(result["by_visibility"]["lt_50"])
