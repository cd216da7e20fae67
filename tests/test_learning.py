"""Learning as a tested property: the capacity check and the learnability probe.

The capacity check (``vgtraj bench capacity``) fits G to a few clips by L2; the probe (``vgtraj bench
learn``) trains the real GAN on toy traffic and reads its samples. These tests assert what the numbers
must show, so a change that leaves the networks unable to learn fails here, not in a user's demo.
"""

import json

import numpy as np
import pytest
import torch

from vgtraj.cli import main
from vgtraj.raster.config import load_raster_config
from vgtraj.sources.toy import toy_clips, toy_scenarios
from vgtraj.training.capacity import fit_clips
from vgtraj.training.probe import verdict


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_toy_scenes_are_valid_traffic_through_the_rasterizer():
    scenes = toy_scenarios(8, seconds=1.6, seed=3)
    for sc in scenes:
        assert sc.num_agents >= 2 and sc.ego == 0 and 2 <= len(sc.lanes) <= 3
        ego_lane = sc.y[0, 0]
        same_lane = np.isclose(sc.y[1:, 0], ego_lane)
        gaps = np.abs(sc.x[1:] - sc.x[0])[same_lane]
        assert (gaps > 4.5).all()  # a car in the ego's lane never drives through the ego
    clips = toy_clips(8, load_raster_config("cpu"), 16, seed=3)
    for clip in clips:
        f = clip.frames
        assert f.shape == (16, 32, 18, 3)
        assert (f[:, 15:17, 8:10] == 0).all()  # the black ego at the centre
        assert ((f == 200).all(-1)).mean() > 0.1  # lane grey
        moved = [k for k in clip.meta["agent_colors"] if k != "ego"]
        assert moved  # at least one other car drawn in the window
    assert toy_clips(2, load_raster_config("cpu"), 8, seed=3)[0].frames.tobytes() == \
        toy_clips(2, load_raster_config("cpu"), 8, seed=3)[0].frames.tobytes()


def test_fit_clips_reports_ratio_against_the_mean_image():
    """A one-parameter 'generator' that can only output a constant cannot beat the mean image."""

    class Constant(torch.nn.Module):
        def __init__(self, shape):
            super().__init__()
            self.value = torch.nn.Parameter(torch.zeros(shape))

        def make_noise(self, n, t, generator=None):
            return torch.zeros(n, 1, t)

        def forward(self, z):
            return self.value.expand(z.shape[0], *self.value.shape)

    clips = np.stack([c.frames for c in toy_clips(4, load_raster_config("cpu"), 8, seed=0)])
    result = fit_clips(Constant((3, 8, 32, 18)), clips, steps=400, lr=0.05)
    assert result["mean_image_loss"] > 0
    assert 0.95 < result["ratio"] < 1.2  # the best a constant can do is the mean image
    assert not result["passes"]


def test_capacity_check_passes_for_the_demo_preset(capsys):
    """The demo preset's generator memorises 4 clips of its own raster well below the mean image."""
    code = main(["bench", "capacity", "--config", "demo", "--raster", "cpu", "--frames", "8", "--steps", "200", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0
    assert result["passes"] and result["ratio"] <= 0.5, result
    assert result["height"] == 32 and result["width"] == 18


def test_capacity_check_repeats_its_number_and_the_seed_sets_the_start(capsys):
    """The same command fits the same G from the same weights; another --seed starts another G."""
    def ratio(seed):
        assert main(["bench", "capacity", "--config", "demo", "--raster", "cpu", "--frames", "8", "--steps", "15",
                     "--seed", str(seed), "--json"]) == 0
        return json.loads(capsys.readouterr().out)["loss"]

    first = ratio(0)
    assert ratio(0) == first and ratio(1) != first


def test_probe_verdict_needs_every_structure_and_no_collapse():
    real = {"ego_present": 1.0, "lane_share": 0.22, "background_share": 0.65, "agents_per_frame": 2.0,
            "diversity": 1.0, "temporal_change": 0.007}
    good = {"ego_present": 0.9, "lane_share": 0.2, "background_share": 0.6, "agents_per_frame": 1.5,
            "diversity": 0.8, "temporal_change": 0.01}
    assert all(c["passes"] for c in verdict(real, good).values())
    for key, bad in (("ego_present", 0.2), ("lane_share", 0.05), ("background_share", 0.1),
                     ("agents_per_frame", 0.5), ("agents_per_frame", 5.0), ("diversity", 0.1),
                     ("temporal_change", 0.0), ("temporal_change", 0.03)):  # frozen; flickering
        checks = verdict(real, {**good, key: bad})
        assert not checks[key]["passes"] and sum(c["passes"] for c in checks.values()) == len(checks) - 1


@pytest.mark.slow
def test_probe_gan_improves_over_initialisation(tmp_path):
    """A short run of the real GAN on toy traffic: samples move from noise towards the real structure."""
    from vgtraj.training.probe import run_probe

    # 250 iterations: at 60 the BatchNorm synthesis's G_ema still draws a white canvas (as at initialisation);
    # at 250 it read ego 0.63, agents 1.81 per frame, lane share 0.095, diversity 0.57 (5 min on 2 vCPUs;
    # that was with R1 gamma 1 and 8-128-frame noise, the probe preset before docs/learning.md's run P).
    result = run_probe(tmp_path, iterations=250, clips=128, samples=16, extra=[
        "--run.wandb", "false", "--trainer.enable_progress_bar", "false", "--samples.every", "1000",
        "--scene_eval.every", "0"])
    assert result["iterations"] == 250
    real, gen, init = result["real"], result["generated"], result["initial"]
    assert (tmp_path / "real").is_dir() and list((tmp_path / "generated").glob("gen-*.tar"))
    assert real["ego_present"] > 0.9 and real["lane_share"] > 0.1 and real["agents_per_frame"] > 1
    # closer to the real structure than the untrained generator, which draws one blank canvas
    assert abs(gen["lane_share"] - real["lane_share"]) < abs(init["lane_share"] - real["lane_share"])
    assert abs(gen["background_share"] - real["background_share"]) < abs(init["background_share"] - real["background_share"])
    assert gen["ego_present"] > init["ego_present"] + 0.3
    assert gen["agents_per_frame"] > 0.3
    assert gen["diversity"] > 0.2  # not one sample for every noise


def test_mode_seeking_penalty_grows_as_clips_stop_depending_on_their_noise():
    from vgtraj.training.module import mode_seeking_penalty

    z = torch.randn(8, 4, 20, generator=torch.Generator().manual_seed(0))
    diverse = torch.randn(8, 3, 4, 6, 5, generator=torch.Generator().manual_seed(1))
    collapsed = diverse[:1].expand(8, -1, -1, -1, -1) + 0.01 * diverse
    assert mode_seeking_penalty(collapsed, z) > 50 * mode_seeking_penalty(diverse, z)
    video = diverse.clone().requires_grad_(True)
    mode_seeking_penalty(video, z).backward()  # G gets a gradient that pushes the two halves apart
    step = -video.grad
    assert ((video[:4] - video[4:]) * (step[:4] - step[4:])).sum() > 0


def test_pooled_mode_seeking_counts_regions_not_speckle():
    """With pool 4, clips that differ only by pixel speckle (equal 4x4 block means) count as one sample,
    clips whose regions differ as different ones; per pixel (pool 1) both count as different."""
    from vgtraj.training.module import mode_seeking_penalty

    z = torch.randn(8, 4, 20, generator=torch.Generator().manual_seed(0))
    base = torch.zeros(8, 3, 2, 8, 8)
    checker = (torch.arange(8)[:, None] + torch.arange(8)[None]) % 2 * 2.0 - 1.0  # block means 0
    speckled = base.clone()
    speckled[4:] += 0.5 * checker
    regions = base.clone()
    regions[4:, :, :, :4, :4] += 0.5
    assert mode_seeking_penalty(speckled, z, pool=4) > 1000 * mode_seeking_penalty(regions, z, pool=4)
    assert mode_seeking_penalty(speckled, z) < mode_seeking_penalty(regions, z)  # pixels: speckle counts more


def test_coverage_pulls_the_fake_nearest_each_real_clip_and_no_other():
    """Each real clip pulls only the fake nearest to it, towards itself; a fake near no real is left alone,
    and a batch whose fakes match its real clips costs nothing."""
    from vgtraj.training.module import coverage_penalty

    g = torch.Generator().manual_seed(0)
    real = torch.rand(3, 3, 4, 8, 6, generator=g) * 2 - 1
    assert coverage_penalty(real.clone(), real) == 0
    fake = torch.cat([real[[2, 0]] + 0.05 * torch.randn(2, 3, 4, 8, 6, generator=g),  # near reals 2 and 0
                      torch.full((2, 3, 4, 8, 6), 0.9)]).requires_grad_(True)  # near no real clip
    coverage_penalty(fake, real).backward()
    moved = fake.grad.abs().flatten(1).sum(dim=1)
    assert moved[0] > 0 and moved[1] > 0 and moved[3] == 0  # the far fakes get no pull
    step = -fake.grad
    assert ((real[2] - fake[0]) * step[0]).sum() > 0  # towards the real clip it is nearest


def test_assignment_coverage_pulls_every_fake_towards_a_real_clip_of_its_own():
    """coverage_match assignment: the fake that no real clip is nearest to is pulled too, towards the one
    real clip the others leave it; a batch whose fakes are the real clips in another order costs nothing."""
    from vgtraj.errors import VgtrajError
    from vgtraj.training.module import coverage_penalty

    g = torch.Generator().manual_seed(0)
    real = torch.rand(3, 3, 4, 8, 6, generator=g) * 2 - 1
    assert coverage_penalty(real[[2, 0, 1]].clone(), real, match="assignment") == 0
    fake = torch.cat([real[[2, 0]] + 0.05 * torch.randn(2, 3, 4, 8, 6, generator=g),  # near reals 2 and 0
                      torch.full((1, 3, 4, 8, 6), 0.9)]).requires_grad_(True)  # far from every real clip
    # real 1 is nearer to one of the first two fakes than to the far one, so the nearest rule skips it
    nearest = torch.cdist(fake.detach().flatten(1), real.flatten(1), p=1).argmin(dim=0)
    assert 2 not in nearest.tolist()
    coverage_penalty(fake, real, match="assignment").backward()
    step = -fake.grad
    assert (step.abs().flatten(1).sum(dim=1) > 0).all()  # every fake is pulled
    for f, r in ((0, 2), (1, 0), (2, 1)):  # each towards its own real clip
        assert ((real[r] - fake[f]) * step[f]).sum() > 0
    with pytest.raises(VgtrajError, match="coverage match"):
        coverage_penalty(fake, real, match="closest")


def test_grey_coverage_leaves_coloured_pixels_to_the_discriminator():
    """coverage_grey: a fake that differs from its real clip only by an agent box in an agent colour costs
    nothing; the same box in lane grey costs as much as plain coverage says."""
    from vgtraj.training.module import coverage_penalty

    real = torch.ones(1, 3, 4, 16, 10)  # white road
    real[:, :, :, :, 4:6] = 200 / 127.5 - 1  # a grey lane
    agent = torch.tensor([54, 95, 217]) / 127.5 - 1  # a renderer agent colour (chroma 0.64)
    coloured, grey = real.clone(), real.clone()
    coloured[:, :, :, 2:6, 1:3] = agent[None, :, None, None, None]
    grey[:, :, :, 2:6, 1:3] = 200 / 127.5 - 1
    assert coverage_penalty(coloured, real, grey_only=True) == 0
    assert coverage_penalty(coloured, real) > 0
    assert torch.isclose(coverage_penalty(grey, real, grey_only=True), coverage_penalty(grey, real))


def test_category_pull_frees_a_pixel_stuck_in_a_saturated_wrong_layer():
    """A fake whose ego box sits firmly in the agent layer: the L1 pull on its frames barely moves the
    layer logits there (the gradient goes through p(1 - p)), the category pull moves them towards the
    ground's ego with a gradient of order one, and a fake drawing its real clip's categories costs about
    nothing."""
    from vgtraj.models.layered import LayeredFrames
    from vgtraj.training.module import category_pull_penalty, coverage_penalty

    head = LayeredFrames(sigma=1.5, gain=1.0)
    real_in = torch.zeros(1, 12, 2, 16, 10)
    real_in[:, 3] = real_in[:, 0] = 20.0  # all ground, background but the ego box
    real_in[:, 0:3, :, 6:10, 4:6] = torch.tensor([-20.0, -20.0, 20.0]).view(1, 3, 1, 1, 1)
    real = LayeredFrames(sigma=1.5, hard=True, gain=1.0)(real_in).detach()
    pairs = (torch.tensor([0]), torch.tensor([0]))
    stuck = real_in.clone()
    stuck[:, 4, :, 6:10, 4:6] = 30.0  # the ego's box drawn in the agent layer, saturated

    def grad(loss):
        x = stuck.clone().requires_grad_(True)
        loss(x).backward()
        return x.grad[:, 3:5, :, 6:10, 4:6]  # the ground and agent layer logits in the box

    l1_push = grad(lambda x: coverage_penalty(head(x), real, pairs=pairs)).abs().amax()
    pull = grad(lambda x: category_pull_penalty(head.log_categories(x), real, head, pairs))
    pixels = 2 * 16 * 10
    assert (pull[:, 1] > 0.5 / pixels).all() and (pull[:, 0] < -0.5 / pixels).all()  # agent down, ground up
    assert l1_push < 0.01 * pull.abs().amin()
    assert category_pull_penalty(head.log_categories(real_in), real, head, pairs) < 1e-6
