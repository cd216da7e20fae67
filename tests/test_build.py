"""Clip cutting, turn balancing, the resumable shard build, parts, info and preview."""

import json
import pickle

import numpy as np
import pytest
from test_raster import make_scene

from vgtraj.cli import main
from vgtraj.raster.build import build_dataset
from vgtraj.raster.config import load_raster_config
from vgtraj.raster.render import SceneRenderer
from vgtraj.raster.resample import ego_track
from vgtraj.raster.windows import balance, cut_windows
from vgtraj.shards import Clip, iter_clips, write_shard
from vgtraj.sources import scenario_to_scenarionet_dict

CFG = load_raster_config("paper", clip_seconds=2.0, stride_seconds=1.0)
NATURAL = load_raster_config(CFG, turn_fraction=-1.0)  # keep every window


def write_scenes(folder, specs):
    """specs: list of (seconds, turn_deg); one ScenarioNet pickle each."""
    folder.mkdir(parents=True, exist_ok=True)
    for i, (seconds, turn) in enumerate(specs):
        sc = make_scene(seconds=seconds, turn_deg=turn, others=[(6.0, 0.0, 0.0, 4.0, 2.0), (-5.0, 3.0, 0.1, 4.0, 2.0)],
                        lights=[(4.0, -3.0, 1 + i % 3)], sid=f"s{i:02d}")
        with open(folder / f"sd_test_s{i:02d}.pkl", "wb") as f:
            pickle.dump(scenario_to_scenarionet_dict(sc), f)
    return folder


def clips_by_key(folder):
    return {c.key: c for c in iter_clips(folder)}


def test_cut_windows_stride_whole_scenes_and_min_seconds():
    sc = make_scene(seconds=5.0, turn_deg=0)
    _, _, heading, valid = ego_track(sc)
    wins = cut_windows(heading, valid, CFG)
    assert [w.start for w in wins] == [0, 10, 20, 30] and all(w.num_frames == 20 for w in wins)
    short = make_scene(seconds=1.2)
    _, _, heading, valid = ego_track(short)
    (only,) = cut_windows(heading, valid, CFG)
    assert only.whole_scene and only.num_frames == 12
    assert cut_windows(heading, valid, load_raster_config("paper", clip_seconds=2.0, min_seconds=1.5)) == []


def test_turning_flag_and_sampler_hits_target_on_mixed_set():
    turning = []
    for i in range(60):  # one scene in six turns 90 deg: natural share ~ 0.2 of windows
        sc = make_scene(seconds=4.0, turn_deg=90 if i % 6 == 0 else 5)
        _, _, heading, valid = ego_track(sc)
        turning += [w.turning for w in cut_windows(heading, valid, CFG)]
    turning = np.array(turning)
    assert 0.1 < turning.mean() < 0.3
    copies = balance(turning, 0.4, "undersample", seed=1)
    keep = np.flatnonzero(copies)
    assert copies.max() == 1 and turning[keep].mean() == pytest.approx(0.4, abs=0.01)
    keep = np.flatnonzero(balance(turning, 0.4, "undersample", max_clips=50, seed=1))
    assert len(keep) == 50 and turning[keep].mean() == pytest.approx(0.4, abs=0.01)
    copies = balance(turning, 0.4, seed=1)  # oversample: every window kept, turning ones repeated
    assert copies.min() == 1 and np.repeat(turning, copies).mean() == pytest.approx(0.4, abs=0.01)
    assert (balance(turning, 0.4, seed=1) == copies).all()
    assert (balance(turning, None) == 1).all() and (balance(turning, 0.4, "off") == 1).all()


def test_build_crash_mid_shard_then_resume_matches_clean_build(tmp_path, monkeypatch):
    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (3.0, 60), (2.5, 0), (1.5, 0), (3.0, 45)])
    clean = build_dataset([scenes], tmp_path / "clean", NATURAL, clips_per_shard=3, progress=False)
    assert clean["counts"]["clips"] == 8 and len(clean["shards"]) == 3
    assert [s["clips"] for s in clean["shards"]] == [2, 3, 3]  # cut between scenes (2, 2+1, 1+2 clips)
    real_render, calls = SceneRenderer.render, {"n": 0}

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 5:  # last clip of the second shard
            raise RuntimeError("power cut")
        return real_render(self, *args, **kwargs)

    out = tmp_path / "crashed"
    monkeypatch.setattr(SceneRenderer, "render", flaky)
    with pytest.raises(RuntimeError, match="power cut"):
        build_dataset([scenes], out, NATURAL, clips_per_shard=3, progress=False)
    assert (out / "clips-000000.tar").exists() and not (out / "clips-000001.tar").exists()
    assert len(list(iter_clips(out / "clips-000000.tar"))) == 2  # only complete shards under final names
    first = (out / "clips-000000.tar").stat().st_mtime_ns
    monkeypatch.setattr(SceneRenderer, "render", real_render)
    again = build_dataset([scenes], out, NATURAL, clips_per_shard=3, progress=False)
    assert (out / "clips-000000.tar").stat().st_mtime_ns == first  # finished shard kept
    assert not list(out.glob("*.tmp"))
    a, b = clips_by_key(tmp_path / "clean"), clips_by_key(out)
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_array_equal(a[k].frames, b[k].frames)
        assert a[k].meta == b[k].meta
        assert all((a[k].truth[c] == b[k].truth[c]).all() for c in a[k].truth)
    assert again["counts"] == clean["counts"]


def test_manifest_card_bad_inputs_and_lossless_round_trip(tmp_path):
    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (3.0, 50), (1.0, 0)])
    (scenes / "sd_test_broken.pkl").write_bytes(b"\x80\x04 not really a pickle")
    man = build_dataset([scenes], tmp_path / "ds", NATURAL, clips_per_shard=4,
                        progress=False, command="vgtraj rasterize scenes --out ds")
    c = man["counts"]
    assert c["skipped"] == 1 and c["scenarios"] == 3 and c["whole_scene_clips"] == 1
    assert c["clips"] == sum(s["clips"] for s in man["shards"]) == 2 * 2 + 1
    assert c["light_frames"]["red"] + c["light_frames"]["yellow"] + c["light_frames"]["green"] > 0
    on_disk = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert on_disk["shards"][0]["sha256"] == man["shards"][0]["sha256"] and len(on_disk["shards"][0]["sha256"]) == 64
    card = (tmp_path / "ds" / "DATA_CARD.md").read_text()
    assert "vgtraj rasterize scenes --out ds" in card and "| clips | 5 |" in card
    # shards hold exactly what the renderer drew
    for clip in iter_clips(tmp_path / "ds"):
        assert clip.truth is not None and clip.meta["num_frames"] == clip.num_frames
    sc = make_scene(seconds=3.0, others=[(6.0, 0.0, 0.0, 4.0, 2.0)])
    ref = SceneRenderer(sc, CFG).render(0, 20, seed=3)
    write_shard(tmp_path / "one" / "x.tar", [ref])
    (back,) = iter_clips(tmp_path / "one")
    np.testing.assert_array_equal(back.frames, ref.frames)


def test_parts_build_one_dataset(tmp_path):
    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (3.0, 60), (2.5, 0), (3.0, 45)])
    whole = build_dataset([scenes], tmp_path / "whole", NATURAL, clips_per_shard=2, progress=False)
    out = tmp_path / "parts"
    for i in (1, 0):  # any order; the last part to finish writes the combined manifest
        assert not (out / "manifest.json").exists()
        build_dataset([scenes], out, NATURAL, part=(i, 2), clips_per_shard=2, progress=False)
    combined = json.loads((out / "manifest.json").read_text())
    assert (out / "DATA_CARD.md").exists()
    ids = lambda folder: sorted((c.meta["scenario_id"], c.meta["window_start"]) for c in iter_clips(folder, False))  # noqa: E731
    per_part = ids(out)
    assert len(per_part) == combined["counts"]["clips"] and len(set(per_part)) == len(per_part)
    assert per_part == ids(tmp_path / "whole")
    assert combined["counts"]["scenarios"] == whole["counts"]["scenarios"] == 4


def test_info_and_preview(tmp_path, capsys):
    sc = make_scene(seconds=3.0, turn_deg=40, others=[(6.0, 0.0, 0.0, 4.0, 2.0)])  # turning: every frame differs
    r = SceneRenderer(sc, CFG)
    write_shard(tmp_path / "real" / "clips-000000.tar", [r.render(0, 20), r.render(10, 20)])
    assert main(["info", str(tmp_path / "real"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info == {"clips": 2, "frames_per_clip": 20, "height": 96, "width": 54, "fps": 10.0, "has_truth": True,
                    "shards": 1}
    gen = Clip("g0", np.full((7, 96, 54, 3), 255, np.uint8), {"fps": 10, "height": 96, "width": 54, "num_frames": 7})
    write_shard(tmp_path / "gen" / "clips-000000.tar", [gen, Clip("g1", gen.frames[:5], dict(gen.meta, num_frames=5))])
    assert main(["info", str(tmp_path / "gen"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["has_truth"] is False and info["frames_per_clip"] == [7, 5]
    gif = tmp_path / "p.gif"
    assert main(["preview", str(tmp_path / "real"), "--out", str(gif), "--clips", "2", "--scale", "3"]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 20 and im.size == (2 * 54 * 3 + 2, 96 * 3)
        first = np.asarray(im.convert("RGB"))
    assert (first[48 * 3 + 1, 27 * 3 + 1] == 0).all()  # ego pixel, upscaled by nearest neighbour
    assert main(["preview", str(tmp_path / "real"), "--out", str(tmp_path / "p.txt")]) == 2
    import cv2

    mp4 = tmp_path / "p.mp4"
    assert main(["preview", str(tmp_path / "real"), "--out", str(mp4), "--clips", "1", "--scale", "2"]) == 0
    video = cv2.VideoCapture(str(mp4))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 20 and int(video.get(cv2.CAP_PROP_FRAME_WIDTH)) == 108


@pytest.mark.slow
def test_killed_process_leaves_no_corrupt_shard(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0)] * 6)
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "vgtraj.cli", "rasterize", str(scenes), "--out", str(out), "--config", "paper",
           "--clips-per-shard", "1", "--turn-fraction", "-1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob("clips-*.tar")):
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    for shard in out.glob("clips-*.tar"):  # whatever exists under a final name is complete
        assert len(list(iter_clips(shard))) == 1
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    clean = tmp_path / "clean"
    assert subprocess.run(cmd[:6] + [str(clean)] + cmd[7:], capture_output=True).returncode == 0
    a, b = clips_by_key(out), clips_by_key(clean)
    assert list(a) == list(b) and len(a) == 6
    assert all((a[k].frames == b[k].frames).all() for k in a)


def test_bench_raster_reports_rates(tmp_path, capsys):
    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (2.0, 30)])
    assert main(["bench", "raster", "--scenes", str(scenes), "--runs", "2", "--json", "--codecs"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 30 + 20 and out["clips"] == 2 and (out["height"], out["width"]) == (96, 54)
    assert out["frames_per_s"] > 0 and out["clips_per_s"] == pytest.approx(out["frames_per_s"] / 25, rel=1e-2)
    assert out["scenes_from"] == "given" and out["naive_frames"] == 50
    # the whole build: both (whole-scene) windows plus one repeat of the straight one (0.5 turning > 0.4)
    assert out["build_repeats"] == 1 and out["build_frames"] == 50 + 30 and out["build_clips"] == 3
    for key in ("build_frames_per_s", "build_frames_per_cpu_s", "render_frames_per_cpu_s", "naive_frames_per_s"):
        assert out[key] > 0, key
    assert out["build_vs_naive"] == pytest.approx(out["build_frames_per_s"] / out["naive_frames_per_s"], abs=0.06)
    assert 0 < out["frame_bytes_per_clip"] < out["bytes_per_clip"]
    # every encoding compared decoded back to the exact frames (compare_codecs raises otherwise)
    used = out["codecs"]["paletted, ISA-L level 1 (used)"]
    assert len(out["codecs"]) == 7 and used["bytes_per_clip"] == out["frame_bytes_per_clip"]
    assert all(c["frames_per_cpu_s"] > 0 and c["bytes_per_clip"] > 0 for c in out["codecs"].values())


def test_naive_renderer_draws_the_same_scene(tmp_path):
    from vgtraj.raster.bench import naive_render

    sc = make_scene(seconds=2.0, others=[(6.0, 0.0, 0.0, 4.0, 2.0)], lights=[(4.0, -3.0, 1)])
    fast = SceneRenderer(sc, CFG).render(0, 10).frames
    naive = naive_render(sc, CFG, 0, 10)
    assert naive.shape == fast.shape
    # same picture up to edge pixels: the ego, the lane, the light and the other box at the same places
    for colour in ([0, 0, 0], [200, 200, 200], [255, 0, 0]):
        a, b = (fast == colour).all(-1), (naive == colour).all(-1)
        assert a.any() and b.any() and (a & b).sum() > 0.6 * min(a.sum(), b.sum()), colour


def test_changed_parameters_refuse_to_resume_into_old_shards(tmp_path):
    from vgtraj.errors import VgtrajError

    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (3.0, 60)])
    build_dataset([scenes], tmp_path / "ds", NATURAL, clips_per_shard=2, progress=False)
    with pytest.raises(VgtrajError, match="other inputs or parameters"):
        build_dataset([scenes], tmp_path / "ds", load_raster_config(NATURAL, lane_width_m=2.0), progress=False)


def test_info_into_a_closed_pipe_is_quiet(tmp_path):
    """`vgtraj info ... | head -1`: once the reader has gone, no traceback and exit 0."""
    import os
    import subprocess
    import sys

    sc = make_scene(seconds=2.0)
    write_shard(tmp_path / "real" / "clips-000000.tar", [SceneRenderer(sc, CFG).render(0, 10)])
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line is written
    try:
        done = subprocess.run([sys.executable, "-m", "vgtraj.cli", "info", str(tmp_path / "real")],
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=60,
                              env={**os.environ, "PYTHONUNBUFFERED": "1"})
    finally:
        os.close(write_end)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr


def test_frames_are_paletted_pngs_any_decoder_reads_losslessly():
    import io

    import cv2
    from PIL import Image

    from vgtraj.shards.codec import encode_frames

    sc = make_scene(seconds=3.0, turn_deg=40, others=[(6.0, 0.0, 0.0, 4.0, 2.0)], lights=[(4.0, -3.0, 3)])
    clip = SceneRenderer(sc, CFG).render(0, 20, seed=5)
    assert clip.indexed is not None  # the renderer hands its labels to the writer
    ext, from_labels = encode_frames(clip.frames, clip.indexed)
    _, from_rgb = encode_frames(clip.frames)  # colours searched in the RGB frames (generated clips)
    for data in (from_labels, from_rgb):
        with Image.open(io.BytesIO(data)) as im:
            assert ext == "frames.png" and im.format == "PNG" and im.mode == "P"
            via_pil = np.asarray(im.convert("RGB"))
        via_cv2 = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
        np.testing.assert_array_equal(via_pil.reshape(clip.frames.shape), clip.frames)
        np.testing.assert_array_equal(via_cv2.reshape(clip.frames.shape), clip.frames)
    # more than 256 colours: an RGB PNG, still lossless
    noise = np.random.default_rng(0).integers(0, 256, (3, 16, 16, 3), dtype=np.uint8)
    _, data = encode_frames(noise)
    with Image.open(io.BytesIO(data)) as im:
        assert im.mode == "RGB" and (np.asarray(im).reshape(noise.shape) == noise).all()


def test_one_process_build_reads_each_scene_once(tmp_path, monkeypatch):
    import vgtraj.raster.build as build
    import vgtraj.sources

    scenes = write_scenes(tmp_path / "scenes", [(3.0, 0), (3.0, 60), (2.5, 0)])
    real, read = vgtraj.sources.iter_scenarios, []

    def counting(*args, **kwargs):
        for sc in real(*args, **kwargs):
            read.append(sc.id)
            yield sc

    monkeypatch.setattr(vgtraj.sources, "iter_scenarios", counting)
    once = build_dataset([scenes], tmp_path / "once", NATURAL, clips_per_shard=2, progress=False)
    assert sorted(read) == ["s00", "s01", "s02"] and not build._SCENES  # cache emptied after the build
    read.clear()
    monkeypatch.setattr(build, "SCENE_CACHE_BYTES", 0)  # nothing kept: the render pass reads again
    twice = build_dataset([scenes], tmp_path / "twice", NATURAL, clips_per_shard=2, progress=False)
    assert sorted(read) == ["s00", "s00", "s01", "s01", "s02", "s02"]
    assert once["counts"] == twice["counts"]
    a, b = clips_by_key(tmp_path / "once"), clips_by_key(tmp_path / "twice")
    assert list(a) == list(b) and all((a[k].frames == b[k].frames).all() and a[k].meta == b[k].meta for k in a)


def test_rendered_clip_frames_come_from_its_labels_and_edits_are_not_lost(tmp_path):
    sc = make_scene(seconds=2.0, others=[(6.0, 0.0, 0.0, 4.0, 2.0)])
    clip = SceneRenderer(sc, CFG).render(0, 10, seed=1)
    labels, palette = clip.indexed
    assert (clip.num_frames, clip.height, clip.width) == labels.shape == (10, 96, 54)
    np.testing.assert_array_equal(clip.frames, palette[labels])
    with pytest.raises(ValueError, match="read-only"):
        clip.frames[0, 0, 0] = 0  # edits go to a copy ...
    edited = clip.frames.copy()
    edited[:, :4] = [255, 0, 0]
    clip.frames = edited  # ... which replaces the labels
    assert clip.indexed is None
    write_shard(tmp_path / "x.tar", [clip])
    (back,) = iter_clips(tmp_path / "x.tar")
    np.testing.assert_array_equal(back.frames, edited)
