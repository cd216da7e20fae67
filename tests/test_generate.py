"""`vgtraj generate`: shards in the clip format, deterministic per seed, any length, clear errors."""

import json

import numpy as np
import pytest
import torch
from test_training_fixtures import trained_run

from vgtraj.cli import main
from vgtraj.errors import InputError
from vgtraj.shards import iter_clips
from vgtraj.training.generate import generate_shards, generator_from_checkpoint, synthesize


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return trained_run(tmp_path_factory.mktemp("training")) / "checkpoints" / "last.ckpt"


def frames_of(folder):
    return {c.key: c.frames for c in iter_clips(folder)}


def test_generated_shards_follow_the_clip_contract(ckpt, tmp_path):
    assert main(["generate", "--ckpt", str(ckpt), "--num", "3", "--seconds", "2.5", "--out", str(tmp_path / "g"),
                 "--seed", "7", "--batch", "2", "--per-shard", "2", "--device", "cpu"]) == 0
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == ["gen-000000.tar", "gen-000001.tar"]
    clips = list(iter_clips(tmp_path / "g"))
    assert len(clips) == 3
    for c in clips:
        assert c.frames.dtype == np.uint8 and c.frames.shape == (25, 24, 16, 3)  # 2.5 s at the data's 10 fps
        assert c.truth is None
        m = c.meta
        assert (m["height"], m["width"], m["fps"], m["num_frames"]) == (24, 16, 10.0, 25)
        assert m["ppm_along"] == 5.0 and m["palette"]["ego"] == [0, 0, 0]  # copied from the training data
        assert m["generator"]["ckpt"] == str(ckpt.resolve()) and m["generator"]["seed"] == m["seed"]
        assert m["source"] == "generated" and m["generator"]["iteration"] == 4


def test_clips_depend_only_on_seed_and_index(ckpt, tmp_path):
    a = frames_of(generate_shards(str(ckpt), 3, 1.6, str(tmp_path / "a"), seed=1, batch=1, device="cpu",
                                  progress=False))
    b = frames_of(generate_shards(str(ckpt), 3, 1.6, str(tmp_path / "b"), seed=1, batch=3, device="cpu",
                                  progress=False))
    c = frames_of(generate_shards(str(ckpt), 3, 1.6, str(tmp_path / "c"), seed=2, batch=3, device="cpu",
                                  progress=False))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert not any(np.array_equal(x, y) for x, y in zip(a.values(), c.values()))
    first = list(a.values())
    assert not np.array_equal(first[0], first[1])  # clips of one run differ


def test_long_clips_assemble_from_chunks(ckpt):
    G, _, _ = generator_from_checkpoint(ckpt, torch.device("cpu"))
    whole = synthesize(G, [5, 6], 96, torch.device("cpu"), chunk_frames=256)
    pieces = synthesize(G, [5, 6], 96, torch.device("cpu"), chunk_frames=32)
    assert whole.shape == (2, 96, 24, 16, 3)
    assert np.abs(whole.astype(int) - pieces.astype(int)).max() <= 1  # float summation order may differ


def test_bad_checkpoints_and_outputs_are_one_line_errors(ckpt, tmp_path, capsys):
    assert main(["generate", "--ckpt", str(tmp_path / "none.ckpt"), "--num", "1", "--seconds", "1",
                 "--out", str(tmp_path / "o")]) == 2
    assert "none.ckpt: no such checkpoint" in capsys.readouterr().err
    junk = tmp_path / "junk.ckpt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a readable checkpoint"):
        generator_from_checkpoint(junk, torch.device("cpu"))
    generate_shards(str(ckpt), 1, 1.0, str(tmp_path / "o"), device="cpu", progress=False)
    assert main(["generate", "--ckpt", str(ckpt), "--num", "1", "--seconds", "1", "--out", str(tmp_path / "o")]) == 2
    assert "already holds 1 generated shard" in capsys.readouterr().err


def test_bench_generate_reports_json(ckpt, capsys):
    assert main(["bench", "generate", "--ckpt", str(ckpt), "--seconds", "1.6", "--runs", "2", "--device", "cpu"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["frames"] == 16 and out["device"] == "cpu" and out["ms_per_clip"] > 0
    assert out["params"] > 0 and len(out["ms_per_clip_runs"]) == 2


def test_decode_flag_chooses_how_a_layered_checkpoint_paints_its_samples(ckpt, tmp_path, capsys):
    """``--decode`` overrides the checkpoint's ``generator.head_decode``: the default and ``soft`` give
    the same clips, ``argmax`` paints every pixel in one layer (only palette colours outside the agents),
    and an RGB-head checkpoint says that argmax needs the layered head."""
    from vgtraj.models.generator import uint8_to_videos
    from vgtraj.models.layered import CATEGORIES
    from vgtraj.training.module import build_generator

    saved = torch.load(ckpt, map_location="cpu", weights_only=True)
    saved["hyper_parameters"]["generator"] = {**saved["hyper_parameters"]["generator"], "head": "layered"}
    torch.manual_seed(0)
    layered = build_generator(saved["hyper_parameters"])
    with torch.no_grad():  # let the agent layer win about half the pixels, as a trained head's does in places
        layered.to_rgb.weight[4] *= 200
        layered.to_rgb.bias[4] += 2.0
    saved["state_dict"] = {**{k: v for k, v in saved["state_dict"].items() if not k.startswith("G_ema.")},
                           **{f"G_ema.{k}": v for k, v in layered.state_dict().items()}}
    path = tmp_path / "layered.ckpt"
    torch.save(saved, path)
    clips = {}
    for decode in (None, "soft", "argmax"):
        out = tmp_path / f"g_{decode}"
        flag = ["--decode", decode] if decode else []
        assert main(["generate", "--ckpt", str(path), "--num", "2", "--seconds", "0.8", "--out", str(out),
                     "--device", "cpu", *flag]) == 0
        clips[decode] = np.stack(list(frames_of(out).values()))
    assert np.array_equal(clips[None], clips["soft"]) and not np.array_equal(clips["soft"], clips["argmax"])
    video = uint8_to_videos(clips["argmax"])
    read = layered.layered.categories(video)
    agent = read == CATEGORIES.index("agent")
    assert agent.any() and (~agent).any()  # both agents and ground drawn
    palette = torch.cat([layered.layered.ground_colours, layered.layered.signal_colours])
    ground = video.movedim(1, -1)[~agent]
    assert ((ground[:, None] - palette).abs().amax(-1).amin(-1) < 0.6 / 127.5).all()  # one uint8 rounding
    assert main(["generate", "--ckpt", str(ckpt), "--num", "1", "--seconds", "0.8", "--out", str(tmp_path / "r"),
                 "--decode", "argmax"]) == 2
    assert "needs a generator with the layered head" in capsys.readouterr().err
