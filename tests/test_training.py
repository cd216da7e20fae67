"""VideoGAN training through `vgtraj train`'s LightningCLI: learning, counters, checkpoints, exact resume."""

import csv

import numpy as np
import pytest
import torch
from test_training_fixtures import tiny_train_args, trained_run

from vgtraj.errors import VgtrajError
from vgtraj.raster.config import DEFAULT_PALETTE
from vgtraj.shards import iter_clips
from vgtraj.training.cli import run_train
from vgtraj.training.generate import load_checkpoint


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return trained_run(tmp_path_factory.mktemp("training"))


def weights(ckpt, prefix):
    return {k[len(prefix):]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)}


def test_outputs_and_counters(run):
    ckpts = sorted(p.name for p in (run / "checkpoints").glob("*.ckpt"))
    assert ckpts == ["iter-0000002.ckpt", "iter-0000004.ckpt", "last.ckpt"]
    last = load_checkpoint(run / "checkpoints" / "last.ckpt")
    assert last["global_step"] == 4  # max_steps counts iterations, not G+D optimiser steps
    assert int(last["state_dict"]["nimg"]) == 4 * 2  # clips seen
    assert last["hyper_parameters"]["raster"]["height"] == 24  # raster linked from the shards' meta
    assert last["hyper_parameters"]["train_frames"] == 8  # linked from data.clip_frames
    assert (run / "samples" / "iter-0000002.gif").is_file() and (run / "config.yaml").is_file()


def test_training_moves_G_D_and_G_ema(run):
    mid = load_checkpoint(run / "checkpoints" / "iter-0000002.ckpt")
    last = load_checkpoint(run / "checkpoints" / "last.ckpt")
    for prefix in ("G.", "D.", "G_ema."):
        a, b = weights(mid, prefix), weights(last, prefix)
        assert any(not torch.equal(a[k], b[k]) for k in a), f"{prefix} did not change"
    g, ema = weights(last, "G."), weights(last, "G_ema.")
    assert any(not torch.equal(g[k], ema[k]) for k in g)  # an average, not a copy
    assert len(last["optimizer_states"]) == 2


def test_D_from_training_separates_real_from_generated(run):
    """The trained D, given a few more steps of its own loss, ranks real clips above G's.

    (After 4 iterations alone the scores are too close to call: G starts from the background colour, so
    its clips are already near-white like the real ones.)
    """
    import torch.nn.functional as F

    from vgtraj.training.module import VideoGAN

    model = VideoGAN.load_from_checkpoint(run / "checkpoints" / "last.ckpt", map_location="cpu")
    real = torch.stack([torch.from_numpy(c.frames[:8]).permute(3, 0, 1, 2) for c in iter_clips(run.parent / "shards")
                        if c.num_frames >= 8]).float() / 127.5 - 1
    with torch.no_grad():
        fake = model.G.eval()(model.G.make_noise(len(real), 8, generator=torch.Generator().manual_seed(0)))
    D = model.D.train()
    opt = torch.optim.Adam(D.parameters(), lr=model.hparams.lr_d, betas=(0.0, 0.99))
    for _ in range(30):
        loss = F.softplus(D(fake)).mean() + F.softplus(-D(real)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        assert D.eval()(real).mean() > D(fake).mean()


def test_resume_repeats_the_uninterrupted_run_exactly(run, tmp_path):
    shards = run.parent / "shards"
    run_train(tiny_train_args(shards, tmp_path / "resumed", max_steps=4,
                              extra=["--ckpt_path", str(run / "checkpoints" / "iter-0000002.ckpt")]))
    a = load_checkpoint(run / "checkpoints" / "last.ckpt")
    b = load_checkpoint(tmp_path / "resumed" / "checkpoints" / "last.ckpt")
    assert b["global_step"] == 4
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k
    for sa, sb in zip(a["optimizer_states"], b["optimizer_states"]):
        for pa, pb in zip(sa["state"].values(), sb["state"].values()):
            assert torch.equal(pa["exp_avg"], pb["exp_avg"])


def test_d_input_blur_fades_linearly_with_clips_seen():
    import json

    from test_training_fixtures import TINY_GENERATOR

    from vgtraj.training.module import VideoGAN

    model = VideoGAN(raster={"height": 24, "width": 16}, train_frames=8, gen_frames=8, width_mult=1 / 32,
                     generator=json.loads(TINY_GENERATOR), blur_sigma=4.0, blur_fade_kimg=1.0)
    sigmas = []
    for clips in (0, 250, 1000, 5000):
        model.nimg.fill_(clips)
        sigmas.append(model.blur_now())
    assert sigmas == [4.0, 3.0, 0.0, 0.0]


class FeatureNet(torch.nn.Module):
    """Stands in for the I3D file's *weights* only: the callback loads it through the real TorchScript path."""

    def forward(self, x: torch.Tensor, rescale: bool = True, resize: bool = True, return_features: bool = True):
        x = x.float() / 255.0
        return torch.stack([x.mean(dim=(1, 2, 3, 4)), x.std(dim=(1, 2, 3, 4)), x[:, 0].mean(dim=(1, 2, 3)),
                            x[:, :, 1:].sub(x[:, :, :-1]).abs().mean(dim=(1, 2, 3, 4))], dim=1)


class Recorder:
    def __init__(self):
        self.logged = []

    def log_metrics(self, metrics, step):
        self.logged.append((step, metrics))


def test_fvd_callback_logs_fvd_with_weights_and_warns_once_without(run, tmp_path, caplog):
    from types import SimpleNamespace

    from vgtraj.training.callbacks import FVDCallback
    from vgtraj.training.module import VideoGAN

    model = VideoGAN.load_from_checkpoint(run / "checkpoints" / "last.ckpt", map_location="cpu")
    recorder = Recorder()
    trainer = SimpleNamespace(global_step=10, is_global_zero=True, loggers=[recorder], default_root_dir=str(tmp_path),
                              datamodule=SimpleNamespace(shard_paths=[str(p) for p in (run.parent / "shards").glob("*.tar")]))
    missing = FVDCallback(i3d_path=str(tmp_path / "i3d_torchscript.pt"), every=5, num_clips=4, lengths=[8])
    with caplog.at_level("WARNING"):
        missing.on_train_batch_end(trainer, model, None, None, 0)
        missing.on_train_batch_end(trainer, model, None, None, 0)
    assert sum("FVD disabled" in r.message for r in caplog.records) == 1 and not recorder.logged

    weights = tmp_path / "features.pt"
    torch.jit.script(FeatureNet()).save(str(weights))
    callback = FVDCallback(i3d_path=str(weights), every=5, num_clips=6, lengths=[8, 40], batch=3)
    callback.on_train_batch_end(trainer, model, None, None, 0)
    (step, metrics), = recorder.logged
    assert step == 10 and set(metrics) == {"fvd/fvd8"}  # no real clip has 40 frames: that length is skipped
    assert metrics["fvd/fvd8"] > 0
    assert len(list((tmp_path / "fvd_cache").glob("real-*.npz"))) == 1  # real statistics cached


def test_nested_options_from_the_command_line_keep_their_types():
    """`--model.augment.translation 0.125` reaches the dict as '0.125'; the module must read it as a number."""
    from vgtraj.training.module import VideoGAN

    model = VideoGAN(raster={"height": 32, "width": 18}, train_frames=8, gen_frames=8, width_mult=0.125,
                     generator={"rgb_gain": "2", "min_period": "[8, 16]"}, augment={"translation": "0.125",
                                                                                    "color": "false"})
    assert model.augment_cfg.translation == 0.125 and model.augment_cfg.color is False
    assert model.hparams.generator == {"rgb_gain": 2, "min_period": [8, 16]}
    assert model.G.rgb_gain == 2


def test_generator_options_from_the_command_line_reach_G_typed(tmp_path):
    """Through `vgtraj train` the module's hyper-parameters are the CLI's config, where
    `--model.generator.output_clamp false` is the string 'false': G, and the G generation rebuilds from the
    checkpoint, must read it as False (a string would be truthy and leave the clamp on)."""
    from test_training_fixtures import make_box_shards

    from vgtraj.training.module import build_generator

    shards = make_box_shards(tmp_path / "shards", shards=1, per_shard=2)
    extra = ["--model.generator.output_clamp", "false", "--model.generator.rgb_gain", "0.5"]
    run_train(tiny_train_args(shards, tmp_path / "run", max_steps=1, every=1, extra=extra))
    hparams = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.ckpt")["hyper_parameters"]
    assert hparams["generator"]["output_clamp"] == "false"  # what the CLI stores ...
    G = build_generator(hparams)
    assert G.output_clamp is False and G.rgb_gain == 0.5  # ... and what G reads
    assert G.mapping[0].weight.shape[0] == 32  # the preset's own options (TINY_GENERATOR) still apply


def test_layered_head_takes_its_colours_from_the_raster_palette():
    """A checkpoint of a run whose raster palette moved the lane and signal colours rebuilds a layered G
    that paints those, not the default palette's."""
    from vgtraj.models.generator import uint8_to_pixels
    from vgtraj.training.module import build_generator

    palette = {"lane": [180, 180, 180], "red": [200, 0, 0], "yellow": [250, 250, 0], "green": [0, 128, 0]}
    hparams = {"width_mult": 1 / 16, "noise_channels": 2, "raster": {"height": 16, "width": 12, "palette": palette},
               "generator": {"head": "layered", "filters_per_channel": 8, "w_dim": 32, "min_period": 4,
                             "max_period": 32}}
    G = build_generator(hparams)
    pixels = lambda keys, pal: uint8_to_pixels(torch.tensor([pal[k] for k in keys]))  # noqa: E731
    torch.testing.assert_close(G.layered.signal_colours, pixels(("red", "yellow", "green"), palette))
    torch.testing.assert_close(G.layered.ground_colours,
                               pixels(("background", "lane", "ego"), {**DEFAULT_PALETTE, **palette}))
    default = build_generator({**hparams, "raster": {"height": 16, "width": 12}}).layered
    torch.testing.assert_close(default.ground_colours[1], pixels(("lane",), DEFAULT_PALETTE)[0])


def test_lr_decay_falls_linearly_to_zero_at_max_steps(run, tmp_path):
    """With model.lr_decay both optimisers' rates at iteration i are their built rates x (1 - i / max_steps)."""
    shards = run.parent / "shards"
    root = tmp_path / "decay"
    run_train(tiny_train_args(shards, root, max_steps=4, extra=["--model.lr_decay", "true"]))
    ckpt = load_checkpoint(root / "checkpoints" / "last.ckpt")
    h = ckpt["hyper_parameters"]
    c = h["r1_interval"] / (h["r1_interval"] + 1)  # D's rate carries the lazy-R1 correction
    (g,), (d,) = (s["param_groups"] for s in ckpt["optimizer_states"])
    assert g["initial_lr"] == h["lr_g"] and abs(d["initial_lr"] - h["lr_d"] * c) < 1e-12
    assert abs(g["lr"] - h["lr_g"] * 0.25) < 1e-12 and abs(d["lr"] - h["lr_d"] * c * 0.25) < 1e-12  # last step: 3


def test_coverage_weight_moves_linearly_to_coverage_end_at_max_steps(run, tmp_path):
    """model.coverage_end: the weight on the coverage pull at iteration i is coverage + (end - coverage) x
    i / max_steps, as logged; without a max_steps there is no end to reach, and training refuses."""
    shards = run.parent / "shards"
    root = tmp_path / "cover"
    run_train(tiny_train_args(shards, root, max_steps=4, extra=["--model.coverage", "10", "--model.coverage_end",
                                                                   "2", "--model.coverage_match", "assignment"]))
    rows = list(csv.DictReader(open(root / "metrics.csv")))
    weights = {int(r["step"]): float(r["loss/coverage_weight"]) for r in rows if r.get("loss/coverage_weight")}
    assert weights == {0: 10.0, 1: 8.0, 2: 6.0, 3: 4.0}
    with pytest.raises(VgtrajError, match="coverage_end needs trainer.max_steps"):
        run_train(tiny_train_args(shards, tmp_path / "endless", max_steps=-1,
                                  extra=["--model.coverage", "10", "--model.coverage_end", "2"]))


def test_sample_variation_rank_counts_the_directions_samples_differ_along():
    """Eight channels that differ between samples by one shared signal read 1, eight independent ones
    about 8; a pattern every sample shares, however strong, is no variation."""
    from vgtraj.training.module import sample_variation_rank

    gen = torch.Generator().manual_seed(0)
    shared = 10.0 * torch.randn(1, 8, 4, 6, 6, generator=gen)  # the same in every sample
    one = torch.randn(16, 1, 4, 6, 6, generator=gen) * torch.randn(1, 8, 1, 1, 1, generator=gen)
    assert float(sample_variation_rank(shared + one)) == pytest.approx(1.0, abs=1e-3)
    assert float(sample_variation_rank(shared + torch.randn(16, 8, 4, 6, 6, generator=gen))) > 7


def test_dynamics_are_logged_and_measuring_them_changes_nothing(run, tmp_path):
    """G's step, drift and each block's say and rank are logged at every logging step (every step in the tiny run);
    a run that logs them at none of its steps ends with the same weights and statistics, so the
    measurement is free of side effects (G's BatchNorm buffers are put back, no gradient is left)."""
    import csv

    from vgtraj.training.module import build_generator

    rows = [r for r in csv.DictReader(open(run / "metrics.csv")) if r.get("dynamics/g_step_l1")]
    assert len(rows) == 4 and all(float(r["dynamics/g_step_l1"]) > 0 for r in rows)
    assert [bool(r.get("dynamics/g_drift_l1")) for r in rows] == [False, True, True, True]
    assert all(float(r["dynamics/real_spread_l1"]) > 0 for r in rows)
    ckpt = load_checkpoint(run / "checkpoints" / "last.ckpt")
    G = build_generator(ckpt["hyper_parameters"])
    say = [f"dynamics/say/t{k}" for k in range(len(G.temporal_blocks))]
    say += [f"dynamics/say/f{k}" for k in range(len(G.frame_blocks))]
    assert all(float(r[key]) > 0 for r in rows for key in say)  # every block of G has its say logged
    channels = [b.conv1.weight.shape[0] for b in [*G.temporal_blocks, *G.frame_blocks]]
    for key, c in zip(say, channels):  # ... and the directions its output varies along, 1 to its channels
        assert all(1.0 <= float(r[key.replace("/say/", "/rank/")]) <= c + 1e-3 for r in rows), key
    root = tmp_path / "quiet"
    run_train(tiny_train_args(run.parent / "shards", root, max_steps=4,
                              extra=["--trainer.log_every_n_steps", "1000"]))
    assert not any(r.get("dynamics/g_step_l1") for r in csv.DictReader(open(root / "metrics.csv")))
    a = load_checkpoint(run / "checkpoints" / "last.ckpt")["state_dict"]
    b = load_checkpoint(root / "checkpoints" / "last.ckpt")["state_dict"]
    assert all(torch.equal(v, b[k]) for k, v in a.items())


def test_d_steps_gives_D_that_many_steps_per_iteration(run, tmp_path):
    """With model.d_steps 3, D's optimiser takes 3 steps per iteration (plus the lazy R1 steps), G's
    one; the extra D steps change where D, and so G, ends up."""
    root = tmp_path / "critic"
    run_train(tiny_train_args(run.parent / "shards", root, max_steps=4, extra=["--model.d_steps", "3"]))

    def steps(ckpt):
        return [int(next(iter(s["state"].values()))["step"]) for s in ckpt["optimizer_states"]]

    base, critic = load_checkpoint(run / "checkpoints" / "last.ckpt"), load_checkpoint(root / "checkpoints" / "last.ckpt")
    r1_steps = 2  # iterations 0 and 2 at r1_interval 2
    assert steps(base) == [4, 4 + r1_steps]
    assert steps(critic) == [4, 4 * 3 + r1_steps]
    g_base, g_critic = weights(base, "G."), weights(critic, "G.")
    assert any(not torch.equal(g_base[k], g_critic[k]) for k in g_base)
    with pytest.raises(VgtrajError, match="d_steps must be at least 1"):
        run_train(tiny_train_args(run.parent / "shards", tmp_path / "bad", max_steps=1, extra=["--model.d_steps", "0"]))


def test_lookahead_pulls_G_and_D_back_to_slow_weights_every_k_iterations_and_resumes_exactly(run, tmp_path):
    """model.lookahead_k 4, alpha 0.25: iterations 0-3 run as without lookahead; after iteration 3 every
    weight of G and D sits a quarter of the way from its start (the slow copy, untouched until then) to
    where the plain run got, and the slow copy equals it. A run resumed from iteration 2 repeats it exactly."""
    from vgtraj.training.module import build_discriminator, build_generator

    shards = run.parent / "shards"
    root = tmp_path / "lookahead"
    look = ["--model.lookahead_k", "4", "--model.lookahead_alpha", "0.25"]
    run_train(tiny_train_args(shards, root, max_steps=4, extra=look))
    base_mid, base_end = (load_checkpoint(run / "checkpoints" / f"iter-000000{i}.ckpt") for i in (2, 4))
    mid, end = (load_checkpoint(root / "checkpoints" / f"iter-000000{i}.ckpt") for i in (2, 4))
    h = end["hyper_parameters"]
    names = [f"G.{n}" for n, _ in build_generator(h).named_parameters()]
    names += [f"D.{n}" for n, _ in build_discriminator(h).named_parameters()]
    start = {n: mid["state_dict"][f"lookahead.slow{i}"] for i, n in enumerate(names)}
    assert all(torch.equal(mid["state_dict"][n], base_mid["state_dict"][n]) for n in names)  # no sync yet
    moved = 0
    for i, n in enumerate(names):
        expected = start[n] + 0.25 * (base_end["state_dict"][n] - start[n])
        assert torch.allclose(end["state_dict"][n], expected, atol=1e-7), n
        assert torch.equal(end["state_dict"][f"lookahead.slow{i}"], end["state_dict"][n])
        moved += not torch.equal(start[n], base_end["state_dict"][n])
    assert moved > len(names) // 2  # the plain run moved most weights, so the pull-back is a real change

    resumed = tmp_path / "resumed"
    run_train(tiny_train_args(shards, resumed, max_steps=4,
                              extra=[*look, "--ckpt_path", str(root / "checkpoints" / "iter-0000002.ckpt")]))
    again = load_checkpoint(resumed / "checkpoints" / "last.ckpt")["state_dict"]
    assert all(torch.equal(v, again[k]) for k, v in end["state_dict"].items())
    with pytest.raises(VgtrajError, match="lookahead_alpha in"):
        run_train(tiny_train_args(shards, tmp_path / "bad", max_steps=1, extra=["--model.lookahead_k", "2",
                                                                                "--model.lookahead_alpha", "0"]))


def test_agent_negatives_score_the_real_batch_with_its_agents_painted_out_as_fakes(run, tmp_path, caplog):
    """model.agent_negatives 0.5: the negatives are the batch's windows that show an agent, with no agent
    pixel left; D's loss gains exactly 0.5 x the fake term on them; a run with it trains to a different D
    and logs D's score of them. Without the data's palette the option is refused."""
    from test_training_fixtures import PALETTE

    from vgtraj.models.generator import uint8_to_videos
    from vgtraj.training.datamodule import ShardDataModule
    from vgtraj.training.module import VideoGAN
    from vgtraj.training.separability import erase_agents

    ckpt = load_checkpoint(run / "checkpoints" / "last.ckpt")
    hparams = {k: v for k, v in ckpt["hyper_parameters"].items() if not k.startswith("_")}
    model = VideoGAN(**{**hparams, "agent_negatives": 0.5})
    model.load_state_dict(ckpt["state_dict"])
    clips = [c.frames[:8] for c in iter_clips(run.parent / "shards") if c.num_frames >= 8][:4]
    windows = np.stack([*clips, np.full_like(clips[0], 255)])  # the last: a white window, no agent
    real = uint8_to_videos(windows)
    negatives = model._agent_negatives({"video": real})
    erased, had = erase_agents(windows, PALETTE)
    assert had.sum() >= 2 and not had[-1]  # the white window has no agent to erase
    assert negatives.shape[0] == had.sum()
    left = (negatives.permute(0, 2, 3, 4, 1) + 1) * 127.5
    near = [(left - torch.tensor(c, dtype=left.dtype)).abs().amax(-1) <= 30 for c in PALETTE.values()]
    assert torch.stack(near).any(0).all()  # every pixel is road, background, ego or a signal
    assert torch.equal(negatives, uint8_to_videos(erased[had]))
    model.hparams.agent_negative_specks = 2  # then the same windows with their agents shrunk to specks as well
    both = model._agent_negatives({"video": real})
    specks = erase_agents(windows[had], PALETTE, specks=2)[0]
    assert torch.equal(both, torch.cat([negatives, uint8_to_videos(specks)]))
    assert model._agent_negatives({"video": real[-1:]}) is None  # nothing to erase, no negatives
    # `vgtraj train`'s data workers make the same negatives beside the step (batch["negatives"])
    data = ShardDataModule(run.parent / "shards", clip_frames=8, batch_size=4, num_workers=0,
                           agent_negatives=True, agent_specks=2)
    batch = data.on_after_batch_transfer(data.on_before_batch_transfer(next(iter(data.train_dataloader())), 0), 0)
    assert "erased" not in batch and batch["negatives"].shape[0] > 0
    assert torch.equal(batch["negatives"], model._agent_negatives({"video": batch["video"]}))
    model.hparams.agent_negative_specks = 0

    fake = uint8_to_videos(windows[::-1].copy())
    with torch.no_grad():
        plain = model._d_loss(fake, real, torch.Generator().manual_seed(0))[0]
        with_negatives = model._d_loss(fake, real, torch.Generator().manual_seed(0), negatives)[0]
        gen = torch.Generator().manual_seed(0)  # the same augmentation draws, in the same order
        model._augment(fake, gen), model._augment(real, gen)
        extra = torch.nn.functional.softplus(model.D(model._augment(negatives, gen))).mean()
    assert torch.allclose(with_negatives - plain, 0.5 * extra)

    root = tmp_path / "negatives"
    with caplog.at_level("INFO", logger="vgtraj.training.datamodule"):
        run_train(tiny_train_args(run.parent / "shards", root, max_steps=2, extra=["--model.agent_negatives", "0.5"]))
    assert "the data workers paint the agents out" in caplog.text  # `vgtraj train` hands the option to the data
    base, nda = (weights(load_checkpoint(r / "checkpoints" / "iter-0000002.ckpt"), "D.") for r in (run, root))
    assert any(not torch.equal(base[k], nda[k]) for k in base)
    rows = csv.DictReader(open(root / "metrics.csv"))
    logged = [r["scores/agents_erased"] for r in rows if r.get("scores/agents_erased")]
    assert len(logged) == 2 and all(np.isfinite(float(v)) for v in logged)  # D's score of the negatives, each step
    with pytest.raises(VgtrajError, match="palette"):
        VideoGAN(raster={"height": 24, "width": 16, "fps": 10.0}, agent_negatives=0.5).setup("fit")


def test_coverage_is_part_of_the_g_step_and_logged(run, tmp_path):
    """model.coverage: G's loss gains the coverage pull (so G trains differently from the same seed without
    it) and every step logs it."""
    root = tmp_path / "coverage"
    run_train(tiny_train_args(run.parent / "shards", root, max_steps=2,
                              extra=["--model.coverage", "10", "--model.coverage_grey", "true"]))
    base, covered = (weights(load_checkpoint(r / "checkpoints" / "iter-0000002.ckpt"), "G.") for r in (run, root))
    assert any(not torch.equal(base[k], covered[k]) for k in base)
    logged = [float(r["loss/coverage"]) for r in csv.DictReader(open(root / "metrics.csv")) if r.get("loss/coverage")]
    assert len(logged) == 2 and all(np.isfinite(v) and v > 0 for v in logged)


def test_category_pull_is_part_of_the_g_step_and_needs_the_layered_head(run, tmp_path):
    """model.category_pull: with the layered head, G's loss gains the pull (G trains differently from the same
    seed without it) and every step logs it; with the RGB head the model says what to set."""
    import json

    from test_training_fixtures import TINY_GENERATOR

    from vgtraj.training.module import VideoGAN

    layered = json.dumps({**json.loads(TINY_GENERATOR), "head": "layered"})
    roots = {pull: tmp_path / f"pull{pull}" for pull in ("0", "1")}
    for pull, root in roots.items():
        run_train(tiny_train_args(run.parent / "shards", root, max_steps=2,
                                  extra=["--model.generator", layered, "--model.category_pull", pull]))
    base, pulled = (weights(load_checkpoint(r / "checkpoints" / "iter-0000002.ckpt"), "G.") for r in roots.values())
    assert any(not torch.equal(base[k], pulled[k]) for k in base)
    logged = [float(r["loss/categories"]) for r in csv.DictReader(open(roots["1"] / "metrics.csv"))
              if r.get("loss/categories")]
    assert len(logged) == 2 and all(np.isfinite(v) and v > 0 for v in logged)
    with pytest.raises(VgtrajError, match="generator.head layered"):
        VideoGAN(raster={"height": 24, "width": 16, "fps": 10.0}, category_pull=1.0)
