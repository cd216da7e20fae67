"""`vgtraj eval` end to end on shards drawn with the extraction's synthetic renderer (real objects, real
extraction, real statistics), plus its error paths."""

import json

import numpy as np
import pytest

from vgtraj.cli import main
from vgtraj.extract.synth import Light, moving_box, render
from vgtraj.metrics.divergence import load_config
from vgtraj.metrics.evaluate import eval_scalars, load_side, score
from vgtraj.metrics.scene_stats import FEATURES, StatsParams
from vgtraj.shards import Clip, write_shard

COLORS = [(60, 90, 220), (200, 60, 200), (40, 160, 160)]


def traffic(n, seed, prefix, scale=1.0, frames=30):
    """Clips with 1-3 vehicles passing the ego (length x ``scale``) and, in most, a red or green light."""
    rng = np.random.default_rng(seed)
    clips = []
    for i in range(n):
        boxes = [
            moving_box(
                f"a{a}",
                frames,
                rng.uniform(-8, 8),
                rng.choice([-3.0, 3.0]),
                rng.uniform(-3, 3),
                length=rng.uniform(4.0, 5.0) * scale,
                width=1.9,
                color=COLORS[a],
            )
            for a in range(rng.integers(1, 4))
        ]
        lights = (
            [Light(rng.uniform(2, 8), 4.0, np.full(frames, rng.choice([1, 3]), np.int8))] if i % 4 else []
        )
        clips.append(render(boxes, lights, num_frames=frames, key=f"{prefix}{i:03d}"))
    return clips


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    write_shard(root / "real.tar", traffic(12, 0, "r"))
    write_shard(root / "gen.tar", traffic(8, 1, "g"))
    rng = np.random.default_rng(5)
    noise = [
        Clip(f"n{i}", rng.integers(0, 256, (30, 96, 54, 3), dtype=np.uint8), {"fps": 10}) for i in range(4)
    ]
    write_shard(root / "noise.tar", noise)
    return root


def run_eval(capsys, *args):
    rc = main(["eval", *map(str, args), "--json", "--no-progress"])
    out = capsys.readouterr().out.strip().splitlines()
    return rc, json.loads(out[-1])


def test_eval_writes_metrics_plots_report_and_an_offline_wandb_run(shards, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    out = tmp_path / "out"
    rc, metrics = run_eval(
        capsys, "--real", shards / "real.tar", "--generated", shards / "gen.tar", "--out", out
    )
    assert rc == 0
    assert set(metrics["features"]) == set(FEATURES)
    for name, f in metrics["features"].items():
        assert {"jsd", "w1", "jsd_floor"} <= set(f), name
    # same generator of traffic on both sides: the object features are measured and close to real
    for name in ("sizes", "density", "rel_speed", "min_edge_distance"):
        assert metrics["features"][name]["n_generated"] > 0 and metrics["features"][name]["jsd"] < 0.35, name
    assert metrics["features"]["ego_speed_red"]["n_real"] > 0  # lights were extracted
    assert json.loads((out / "metrics.json").read_text())["features"] == metrics["features"]
    for name in ("static", "dynamics", "lights"):
        assert (out / f"{name}.png").stat().st_size > 0 and (out / f"{name}.svg").stat().st_size > 0
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and html.count("data:image/gif;base64,") == 2
    assert metrics["config_hash"] and metrics["feature_version"] >= 2
    gen_s = metrics["structure"]["generated"]
    assert gen_s["ego_present"] > 0.95 and gen_s["agents_per_frame"] > 0.5 and 0.5 < gen_s["diversity"] < 2
    ladder = metrics["ladder"]
    assert ladder["held_out_clips"] == 6 and ladder["reference_clips"] == 6
    rungs = ladder["rungs"]
    assert set(rungs) == {"real (held out)", "frozen", "shuffled", "generated"}
    # frozen clips have no motion, shuffled ones no smooth motion: their relative speeds are far off real
    for rung in ("frozen", "shuffled"):
        assert rungs[rung]["features"]["rel_speed"] > rungs["real (held out)"]["features"]["rel_speed"] + 0.1, rung
    summary = (out / "summary.md").read_text()
    assert "Realism ladder" in summary and "id='ladder'" in html
    # the structural read of both sides, with standard errors and the ratio a reader checks
    row = next(line for line in summary.splitlines() if line.startswith("| agents_per_frame |"))
    ratio = gen_s["agents_per_frame"] / metrics["structure"]["real"]["agents_per_frame"]
    assert row.count("±") == 2 and row.endswith(f"| {ratio:.2f} |")
    assert "generated ÷ real" in html
    # object permanence: the same traffic on both sides, so few tracks are born in mid-frame on either
    p = metrics["permanence"]
    born = next(line for line in summary.splitlines() if line.startswith("| born away from the border |"))
    assert born == (f"| born away from the border | {100 * p['real']['born_away_rate']:.1f} % | "
                    f"{100 * p['generated']['born_away_rate']:.1f} % |")
    assert p["generated"]["born_away_rate"] < 0.25
    lasting = next(line for line in summary.splitlines() if line.startswith("| detections in tracks of"))
    assert lasting.endswith(f"| {100 * p['generated']['long_track_share']:.1f} % |")
    scalars = eval_scalars(metrics)  # what training logs to metrics.csv
    assert scalars["eval/permanence/born_away_rate"] == p["generated"]["born_away_rate"]
    assert scalars["eval/permanence_real/died_away_rate"] == p["real"]["died_away_rate"]
    assert metrics["wandb"]["mode"] == "offline"
    media = next((out / "wandb").glob("offline-run-*")) / "files" / "media"
    assert len(list((media / "images" / "eval" / "figures").glob("*.png"))) == 3
    assert list((media / "table" / "eval").glob("pdfs*.table.json"))  # binned PDFs, not raw samples


def test_noise_clips_score_far_above_the_real_floor(shards):
    """The sanity ceiling: real vs noise must be far worse than real vs real (API level, no plots)."""
    params = StatsParams.from_config(load_config())
    real = load_side(shards / "real.tar", "real", params, progress=False)
    noise = load_side(shards / "noise.tar", "generated", params, progress=False)
    metrics, _ = score(real, noise, load_config())
    f = metrics["features"]["unknown_per_frame"]
    assert f["jsd"] > 0.5 and f["above_floor"] is True
    assert metrics["mean_jsd"] > 3 * metrics["mean_jsd_floor"]
    assert metrics["counts"]["generated_clips"] == 4
    real_s, noise_s = metrics["structure"]["real"], metrics["structure"]["generated"]
    assert real_s["ego_present"] > 0.95 and noise_s["ego_present"] == 0
    assert noise_s["lane_share"] < 0.02 and noise_s["diversity"] > 2  # noise: no lanes, far too varied


def test_missing_and_corrupt_inputs_are_one_line_errors(shards, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "disabled")
    rc = main(
        [
            "eval",
            "--real",
            str(shards / "real.tar"),
            "--generated",
            str(tmp_path / "nope"),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "nope" in err and "no such shard" in err and "Traceback" not in err
    bad = tmp_path / "bad.tar"
    bad.write_bytes(b"this is not a tar file at all" * 20)
    rc = main(
        ["eval", "--real", str(bad), "--generated", str(shards / "gen.tar"), "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "bad.tar" in err
    assert not (tmp_path / "o" / "report.html").exists()


@pytest.mark.slow
def test_eval_from_a_tiny_checkpoint(tmp_path_factory, tmp_path, capsys, monkeypatch):
    from test_training_fixtures import trained_run

    monkeypatch.setenv("WANDB_MODE", "disabled")
    run = trained_run(tmp_path_factory.mktemp("training"))
    rc, metrics = run_eval(
        capsys,
        "--real",
        run.parent / "shards",
        "--ckpt",
        run / "checkpoints" / "last.ckpt",
        "--num",
        3,
        "--seconds",
        1.5,
        "--out",
        tmp_path,
    )
    assert (
        rc == 0 and metrics["counts"]["generated_clips"] == 3 and metrics["counts"]["generated_frames"] == 45
    )
    assert set(metrics["features"]) == set(FEATURES) and metrics["inputs"]["ckpt"].endswith("last.ckpt")
    assert list((tmp_path / "generated").glob("gen-*.tar")) and (tmp_path / "report.html").is_file()


@pytest.mark.slow
def test_callback_logs_scene_statistics_during_training(tmp_path_factory, tmp_path, monkeypatch):
    """SceneStatsEval inside a real (tiny) `vgtraj train` run with an offline W&B logger."""
    from test_training_fixtures import tiny_train_args, trained_run

    from vgtraj.training.cli import run_train

    monkeypatch.setenv("WANDB_MODE", "offline")
    shards = trained_run(tmp_path_factory.mktemp("training")).parent / "shards"
    args = tiny_train_args(
        shards,
        tmp_path,
        max_steps=2,
        every=2,
        extra=[
            "--trainer.callbacks+=vgtraj.metrics.callback.SceneStatsEval",
            "--trainer.callbacks.every=2",
            "--trainer.callbacks.num_clips=3",
            "--trainer.callbacks.seconds=1.0",
        ],
    )
    args[args.index("--run.wandb") + 1] = "true"
    run_train(args)
    assert sorted(p.name for p in (tmp_path / "eval" / "iter-0000002").glob("*.png")) == [
        "dynamics.png",
        "lights.png",
        "static.png",
    ]
    media = next((tmp_path / "wandb").glob("offline-run-*")) / "files" / "media"
    assert {p.name.split("_")[0] for p in (media / "images" / "eval" / "figures").glob("*.png")} == {
        "static",
        "dynamics",
        "lights",
    }
    assert list((media / "table" / "eval").glob("pdfs*.json"))
    import csv

    with open(tmp_path / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval/structure/agents_per_frame")]
    assert rows and {"eval/mean_jsd", "eval/structure/ego_present", "eval/structure_real/lane_share",
                     "eval/features_above_floor", "eval/structure/variation_rank",
                     "eval/structure_real/variation_rank"} <= set(rows[0])
    d_read = [r for r in rows if r.get("eval/d_agents/erased_lower_share")]  # the run's D on real agents
    assert d_read and all(0.0 <= float(r["eval/d_agents/erased_lower_share"]) <= 1.0 for r in d_read)
    html = (tmp_path / "report.html").read_text()  # written by the callback itself
    assert "id='learning-curves'" in html and "eval/structure/lane_share" in html
    assert main(["report", str(tmp_path)]) == 0


def test_training_report_plots_the_logged_evaluations(tmp_path, capsys):
    header = ["epoch", "step", "loss/d", "eval/mean_jsd", "eval/sizes/jsd", "eval/structure/agents_per_frame",
              "eval/structure_real/agents_per_frame", "eval/structure/diversity", "eval/structure/variation_rank",
              "eval/structure_real/variation_rank"]
    lines = [",".join(header), "0,10,0.5,,,,,,,"]
    for step, jsd in ((100, 0.9), (200, 0.6), (300, 0.4)):
        lines.append(f"0,{step},,{jsd},{jsd},{jsd:.1f},1.2,{1 - jsd:.1f},{4 * (1 - jsd):.1f},5.0")
    (tmp_path / "metrics.csv").write_text("\n".join(lines) + "\n")
    assert main(["report", str(tmp_path)]) == 0
    html = (tmp_path / "report.html").read_text()
    assert "id='learning-curves'" in html and html.count("data:image/png;base64,") == 1
    assert "<td>eval/mean_jsd</td><td>300</td><td>0.400</td>" in html
    assert "id='g-dynamics'" not in html  # no dynamics/* columns: no figure for them
    lines[0] += ",dynamics/g_step_l1,dynamics/say/t0,dynamics/say/f0,dynamics/rank/t0,dynamics/rank/f0"
    lines[1:] = [line + ",0.05,0.01,0.02,3.5,8.0" for line in lines[1:]]
    (tmp_path / "metrics.csv").write_text("\n".join(lines) + "\n")
    assert main(["report", str(tmp_path)]) == 0
    html = (tmp_path / "report.html").read_text()
    assert "id='g-dynamics'" in html and html.count("data:image/png;base64,") == 2
    (tmp_path / "metrics.csv").write_text("epoch,step,loss/d\n0,1,0.5\n")
    assert main(["report", str(tmp_path)]) == 2
    assert "no eval/* columns" in capsys.readouterr().err


def test_extracted_tables_folder_gives_the_same_statistics_as_the_shards(shards, tmp_path):
    from vgtraj.extract import extract_clip, write_tables
    from vgtraj.shards import iter_clips

    for clip in iter_clips(shards / "real.tar"):
        write_tables(extract_clip(clip), tmp_path)
    params = StatsParams()
    from_shards = load_side(shards / "real.tar", "real", params, progress=False).stats
    from_tables = load_side(tmp_path, "real", params, progress=False).stats
    for name in ("sizes", "rel_speed", "min_edge_distance", "ego_speed_red"):
        assert np.allclose(
            np.sort(from_shards.samples[name]), np.sort(from_tables.samples[name]), atol=1e-5
        ), name


def test_blank_clips_count_from_shards_and_from_tables_alike(shards, tmp_path):
    """4 clips with traffic + 8 white ones: 12 clips and all their frames on both paths."""
    from vgtraj.extract import extract_clip, write_tables

    good = traffic(4, 3, "g")
    white = [Clip(f"w{i}", np.full((30, 96, 54, 3), 255, np.uint8), dict(good[0].meta, clip_id=f"w{i}"))
             for i in range(8)]
    write_shard(tmp_path / "mixed.tar", good + white)
    for clip in good + white:
        write_tables(extract_clip(clip), tmp_path / "tables")
    params = StatsParams()
    from_shards = load_side(tmp_path / "mixed.tar", "generated", params, progress=False)
    from_tables = load_side(tmp_path / "tables", "generated", params, progress=False)
    assert len(from_shards.stats.clips) == len(from_tables.stats.clips) == 12
    assert from_shards.stats.num_frames == from_tables.stats.num_frames == 360
    assert np.array_equal(np.sort(from_shards.stats.samples["density"]), np.sort(from_tables.stats.samples["density"]))
    real = load_side(shards / "real.tar", "real", params, progress=False)
    a, _ = score(real, from_shards, load_config())
    b, _ = score(real, from_tables, load_config())
    assert a["features"]["density"]["jsd"] == pytest.approx(b["features"]["density"]["jsd"])


def test_tables_without_frame_counts_are_refused(tmp_path):
    import pyarrow.parquet as pq

    from vgtraj.extract import extract_clip, write_tables
    from vgtraj.extract.tables import read_frame_counts

    tracks, _ = write_tables(extract_clip(traffic(1, 4, "t")[0]), tmp_path)
    pq.write_table(pq.read_table(tracks).replace_schema_metadata({}), tracks)
    with pytest.raises(Exception, match="re-run `vgtraj extract`"):
        read_frame_counts(tmp_path)


def test_compare_to_refuses_another_evaluation_config(shards, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "disabled")
    rc, first = run_eval(capsys, "--real", shards / "real.tar", "--generated", shards / "gen.tar", "--out", tmp_path / "a")
    rc, second = run_eval(capsys, "--real", shards / "real.tar", "--generated", shards / "gen.tar", "--out",
                          tmp_path / "b", "--compare-to", tmp_path / "a" / "metrics.json")
    assert rc == 0 and second["compared_to"]["config_matches"] is True
    assert second["compared_to"]["mean_jsd_delta"] == pytest.approx(0.0)  # the same inputs twice
    other = tmp_path / "other.yaml"
    other.write_text((load_config.__globals__["DEFAULT_CONFIG"]).read_text().replace("bins: 60", "bins: 30"))
    args = ["eval", "--real", str(shards / "real.tar"), "--generated", str(shards / "gen.tar"), "--out",
            str(tmp_path / "c"), "--config", str(other), "--compare-to", str(tmp_path / "a" / "metrics.json")]
    assert main(args) == 2
    assert "not comparable" in capsys.readouterr().err
    assert main([*args, "--allow-config-mismatch", "--no-progress"]) == 0
    assert "not comparable" in capsys.readouterr().out


def test_repeated_clip_keys_are_counted_as_separate_clips(shards):
    from vgtraj.metrics.evaluate import side_from_clips
    from vgtraj.shards import iter_clips

    clips = list(iter_clips(shards / "gen.tar"))
    side = side_from_clips(clips + clips, "generated", StatsParams(), ["twice"], progress=False)
    assert side.num_clips == 2 * len(clips) and side.stats.num_frames == 2 * sum(c.num_frames for c in clips)


def test_clips_carry_their_split_group_and_a_repeated_key_keeps_its_group(shards):
    from vgtraj.metrics.evaluate import side_from_clips
    from vgtraj.shards import Clip, iter_clips

    clips = list(iter_clips(shards / "gen.tar"))
    grouped = [Clip(c.key, c.frames, {**c.meta, "split_group": "nuscenes:scene-1"}) for c in clips[:2]]
    side = side_from_clips(clips + clips[:1] + grouped, "real", StatsParams(), ["mixed"], progress=False)
    groups = dict(zip(side.stats.clips, side.stats.clip_groups))
    assert groups[clips[0].key] == groups[f"{clips[0].key}#1"] == clips[0].key  # no split_group: the key as read
    assert groups[f"{clips[0].key}#2"] == groups[f"{clips[1].key}#1"] == "nuscenes:scene-1"
    assert groups[clips[2].key] == clips[2].key
