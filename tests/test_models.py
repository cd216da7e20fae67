"""Generator and discriminator: shapes for any H×W and length, determinism, exact chunking, gradients."""

import colorsys

import pytest
import torch
import torch.nn.functional as F

from vgtraj.errors import VgtrajError
from vgtraj.models import Discriminator, Generator, count_params, spatial_plan
from vgtraj.models.generator import uint8_to_pixels
from vgtraj.models.layered import CATEGORIES, LayeredFrames, band_to_rgb
from vgtraj.models.noise import LocalNoise, TemporalNoise
from vgtraj.raster.colors import HUE_RANGE_DEG, SAT_RANGE, VAL_RANGE
from vgtraj.raster.config import DEFAULT_PALETTE


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny convs gain nothing from threads, and on a shared 2-vCPU box spinning threads cost 10x."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def tiny_generator(height=24, width=14, seed=0, **kwargs):
    """In eval mode, as generation uses G_ema (training mode moves the magnitude EMAs every call). The
    ``batchnorm`` synthesis first gets running statistics from a few training-mode passes, as it would
    in training: at their initial (0, 1) the default-initialised convs shrink every sample to one colour.
    Its w biases (zero at initialisation) are made random, so the tests see w enter at every level."""
    torch.manual_seed(seed)
    G = Generator(height, width, width_mult=1 / 16, noise_channels=2, filters_per_channel=8, w_dim=32,
                  min_period=4, max_period=32, **kwargs)
    if G.synthesis == "batchnorm":
        with torch.no_grad():
            for block in [*G.temporal_blocks, *G.frame_blocks]:
                block.w_bias.weight.normal_(0.0, 0.3)
            for k in range(20):
                G(noise(G, 4, 8, 1000 + k))
    return G.eval()


def noise(G, batch, frames, seed):
    return G.make_noise(batch, frames, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("hw", [(58, 32), (78, 44), (96, 54), (116, 64), (154, 86), (20, 36), (5, 3)])
def test_spatial_plan_halves_four_times_down_to_a_sixteenth(hw):
    sizes = spatial_plan(*hw)
    assert sizes[-1] == hw and len(sizes) == 5
    assert sizes[0] == (-(-hw[0] // 16), -(-hw[1] // 16))
    for (h0, w0), (h1, w1) in zip(sizes[:-1], sizes[1:]):  # each stage is ×2 then a crop of ≤ 1 px
        assert 2 * h0 - 1 <= h1 <= 2 * h0 and 2 * w0 - 1 <= w1 <= 2 * w0


def test_block_plan_follows_the_reference_low_resolution_network():
    """36×64 (the reference's frame): T0 at 3×4, T1-T2 at 5×8, T3-T5 at 9×16, four per-frame blocks."""
    G = Generator(36, 64, width_mult=1 / 64, filters_per_channel=4, w_dim=16, min_period=4, max_period=8)
    grid = G.sizes[0]
    seen = []
    for block in G.temporal_blocks:
        grid = block.size or grid
        seen.append(grid)
    assert seen == [(3, 4), (5, 8), (5, 8), (9, 16), (9, 16), (9, 16)]
    assert [b.size for b in G.frame_blocks] == [(18, 32), None, (36, 64), None]
    assert [b.conv1.weight.shape[0] for b in G.temporal_blocks] == [8, 8, 8, 8, 4, 4]  # 512 ... 256 / 64
    assert [b.conv1.weight.shape[0] for b in G.frame_blocks] == [2, 2, 1, 1]  # 128, 128, 64, 64 / 64


def test_magnitude_ema_moves_in_training_only_and_eval_is_batch_independent():
    G = tiny_generator()
    z = noise(G, 3, 8, 0)
    G.train()
    with torch.no_grad():
        G(z)
    moved = [float(m.magnitude_ema) for m in G.modules() if hasattr(m, "magnitude_ema")]
    assert moved and all(abs(v - 1.0) > 1e-4 for v in moved)
    G.eval()
    with torch.no_grad():
        together = G(z)
        alone = torch.cat([G(z[i:i + 1]) for i in range(3)])
    assert [float(m.magnitude_ema) for m in G.modules() if hasattr(m, "magnitude_ema")] == moved
    torch.testing.assert_close(together, alone, atol=1e-5, rtol=0)


@pytest.mark.parametrize("synthesis", ["modulated", "batchnorm"])
def test_generator_starts_from_the_background_colour(synthesis):
    """rgb_offset: at initialisation the frame is the background plus small deviations (both heads are
    linear, so white is not at the flat end of a tanh)."""
    G = tiny_generator(rgb_offset=(1.0, 1.0, 1.0), synthesis=synthesis)
    with torch.no_grad():
        video = G.eval()(noise(G, 2, 8, 0))
    assert abs(float(video.mean()) - 1.0) < 0.3
    with torch.no_grad():
        assert abs(float(tiny_generator(synthesis=synthesis)(noise(G, 2, 8, 0)).mean())) < 0.3


@pytest.mark.parametrize("hw,frames", [((96, 54), 3), ((58, 32), 17), ((20, 36), 33), ((5, 3), 1)])
def test_generator_output_shape_follows_config(hw, frames):
    G = tiny_generator(*hw)
    z = noise(G, 2, frames, 1)
    assert z.shape == (2, 2, frames + G.num_extra_noise_frames)
    with torch.no_grad():
        video = G(z)
    assert video.shape == (2, 3, frames, *hw)
    assert torch.isfinite(video).all() and video.abs().max() < 10


def test_generation_deterministic_per_seed_and_different_across_seeds():
    G1, G2 = tiny_generator(seed=3), tiny_generator(seed=3)
    for a, b in zip(G1.state_dict().values(), G2.state_dict().values()):
        assert torch.equal(a, b)
    with torch.no_grad():
        v1, v2 = G1(noise(G1, 1, 8, 7)), G2(noise(G2, 1, 8, 7))
        v3 = G1(noise(G1, 1, 8, 8))
    assert torch.equal(v1, v2)
    assert (v1 - v3).abs().mean() > 1e-3
    assert (tiny_generator(seed=4)(noise(G1, 1, 8, 7)) - v1).abs().mean() > 1e-3


@pytest.mark.parametrize("synthesis,local,head", [("modulated", 0, "rgb"), ("batchnorm", 0, "rgb"),
                                                 ("batchnorm", 3, "rgb"), ("batchnorm", 0, "hard"),
                                                 ("batchnorm", 0, "argmax")])
@pytest.mark.parametrize("chunk", [32, 50, 1000])
def test_chunked_synthesis_equals_one_pass(chunk, synthesis, local, head):
    """Chunks are G(z) cut in time; under ``head_decode argmax`` they are G(z, decode=True)."""
    layered = dict(head="layered", head_hard=head == "hard", head_decode="argmax" if head == "argmax" else "soft")
    G = tiny_generator(synthesis=synthesis, local_noise=local, **(layered if head != "rgb" else {}))
    z = noise(G, 2, 90, 5)
    with torch.no_grad():
        full = G(z, decode=head == "argmax")
        pieces = list(G.synthesize_chunks(z, chunk_frames=chunk))
    assert len(pieces) == -(-90 // max(32, chunk // 32 * 32))
    torch.testing.assert_close(torch.cat(pieces, dim=2), full, atol=1e-5, rtol=0)


@pytest.mark.parametrize("synthesis,local", [("modulated", 0), ("batchnorm", 0), ("modulated", 2), ("batchnorm", 2)])
def test_longer_video_starts_with_the_shorter_one(synthesis, local):
    """Time grids are anchored at frame 0, so a video's prefix does not depend on its length."""
    G = tiny_generator(synthesis=synthesis, local_noise=local)
    z = noise(G, 1, 45, 2)
    with torch.no_grad():
        long = G(z)
        short = G(z[:, :, : 20 + G.num_extra_noise_frames])
    torch.testing.assert_close(short, long[:, :, :20], atol=1e-5, rtol=0)
    assert (long[:, :, 20:] - long[:, :, 19:20]).abs().max() > 1e-4  # the video does move


def test_batchnorm_synthesis_uses_running_statistics_in_eval_and_batch_statistics_in_training():
    """Generation (eval mode) must not depend on which clips share a batch; training normalises by the
    batch and moves the running statistics that generation then uses."""
    G = tiny_generator(synthesis="batchnorm")
    z = noise(G, 3, 8, 1)
    with torch.no_grad():
        together = G(z)
        alone = torch.cat([G(z[i:i + 1]) for i in range(3)])
        torch.testing.assert_close(together, alone, atol=1e-5, rtol=0)
        before = G.project_norm.running_var.clone()
        G.train()
        trained = G(z)
    assert not torch.equal(G.project_norm.running_var, before)
    assert (trained - together).abs().max() > 1e-3
    with pytest.raises(VgtrajError, match="synthesis must be"):
        tiny_generator(synthesis="adain")


def _participation_ratio(x: torch.Tensor) -> float:
    """How many directions carry the channels' variance ([B, C, ...]: 1 when all carry one signal)."""
    f = x.transpose(0, 1).flatten(1)
    eig = torch.linalg.eigvalsh(torch.cov(f)).clamp(min=0)
    return float(eig.sum() ** 2 / eig.square().sum())


def test_group_whitening_keeps_apart_channels_that_batchnorm_leaves_carrying_one_signal():
    """16 channels that are one signal plus half as much noise each: BatchNorm gives each unit variance and
    leaves them mostly one direction; whitening spreads the variance over the directions the noise opens
    (five Newton-Schulz steps whiten directions down to about 1/100 of the strongest; weaker ones only
    partly). In eval mode it is the fixed map of its running statistics, whatever the batch."""
    from vgtraj.models.layers import GroupWhitening

    gen = torch.Generator().manual_seed(0)
    signal = torch.randn(8, 1, 4, 5, 5, generator=gen)
    x = signal + 0.5 * torch.randn(8, 16, 4, 5, 5, generator=gen) + torch.arange(16.0)[None, :, None, None, None]
    assert _participation_ratio(torch.nn.BatchNorm3d(16)(x)) < 2
    white = GroupWhitening(16)
    y = white(x)
    assert _participation_ratio(y) > 8
    torch.testing.assert_close(y.mean(dim=(0, 2, 3, 4)), torch.zeros(16), atol=1e-4, rtol=0)
    for _ in range(60):
        white(x)
    white.eval()
    with torch.no_grad():
        together, alone = white(x), torch.cat([white(x[i:i + 1]) for i in range(8)])
    torch.testing.assert_close(together, alone, atol=1e-5, rtol=0)
    assert _participation_ratio(together) > 8


@pytest.mark.parametrize("norm,whitened,chunk", [("whiten", 1 + 2 * 10, 32), ("whiten", 1 + 2 * 10, 1000),
                                                  ("whiten_temporal", 1 + 2 * 6, 32)])
def test_whitened_synthesis_is_batch_independent_and_chunks_exactly(norm, whitened, chunk):
    G = tiny_generator(synthesis="batchnorm", norm=norm)
    assert sum(type(m).__name__ == "GroupWhitening" for m in G.modules()) == whitened
    z = noise(G, 3, 70, 4)
    with torch.no_grad():
        full = G(z)
        alone = torch.cat([G(z[i:i + 1]) for i in range(3)])
        pieces = torch.cat(list(G.synthesize_chunks(z, chunk_frames=chunk)), dim=2)
    torch.testing.assert_close(alone, full, atol=1e-5, rtol=0)
    torch.testing.assert_close(pieces, full, atol=1e-5, rtol=0)
    assert (full[0] - full[1]).abs().mean() > 1e-3
    with pytest.raises(VgtrajError, match="norm must be one of"):
        tiny_generator(synthesis="batchnorm", norm="layer")


def test_noise_too_short_or_misshaped_is_a_clear_error():
    G = tiny_generator()
    with pytest.raises(VgtrajError, match="at least"):
        G(torch.zeros(1, 2, G.num_extra_noise_frames))
    with pytest.raises(VgtrajError, match="noise must be"):
        G(torch.zeros(1, 3, G.num_extra_noise_frames + 4))


def test_filtered_noise_has_unit_variance_and_longer_periods_vary_slower():
    bank = TemporalNoise(channels=2, filters_per_channel=4, min_period=(6, 8), max_period=(60, 80))
    assert bank.length == 81  # longest period 80 → 81 odd taps
    y = bank(torch.randn(4, 2, 20000, generator=torch.Generator().manual_seed(0)))
    assert y.shape == (4, 8, 20000 - 80)
    torch.testing.assert_close(y.var(dim=(0, 2)), torch.ones(8), atol=0.15, rtol=0)
    step_var = (y[..., 1:] - y[..., :-1]).var(dim=(0, 2))  # high-frequency content
    assert step_var[3] < step_var[0] / 20 and step_var[7] < step_var[4] / 20


def test_local_noise_maps_have_unit_variance_and_vary_slowly():
    local = LocalNoise(channels=2, grid=(3, 2), sigma=8.0, max_half=100)
    assert local.half == 24 and local.z_channels == 12
    z = torch.randn(4, 12, 20000, generator=torch.Generator().manual_seed(0))
    maps = local(z, torch.arange(24, 20000 - 24))
    assert maps.shape == (4, 2, 20000 - 48, 3, 2)
    torch.testing.assert_close(maps.var(dim=(0, 2)), torch.ones(2, 3, 2), atol=0.1, rtol=0)
    assert (maps[:, :, 1:] - maps[:, :, :-1]).var() < 0.05  # white noise: 2
    # each map is its own cell's noise, filtered (a plain convolution, centred)
    plain = torch.nn.functional.conv1d(z[:, 1 * 6 + 2 * 2 + 0: 1 * 6 + 2 * 2 + 1], local.taps[None, None])
    torch.testing.assert_close(local(z, torch.tensor([24, 29, 33]))[:, 1, :, 2, 0], plain[:, 0, [0, 5, 9]])
    assert LocalNoise(1, (1, 1), sigma=50.0, max_half=10).half == 10  # capped inside G's noise margin


@pytest.mark.parametrize("synthesis", ["modulated", "batchnorm"])
def test_local_noise_rides_in_g_noise_and_changes_the_clips(synthesis):
    G = tiny_generator(synthesis=synthesis, local_noise=3, local_noise_block=4)
    grid = G.sizes[2]  # the default plan doubles space in T1 and T3, so T4 works on the third grid
    assert G.local.grid == grid and G.z_channels == 2 + 3 * grid[0] * grid[1]
    z = noise(G, 2, 16, 0)
    assert z.shape[1] == G.z_channels
    other_local, other_temporal = z.clone(), z.clone()
    other_local[:, 2:] = torch.randn(other_local[:, 2:].shape, generator=torch.Generator().manual_seed(1))
    other_temporal[:, :2] = torch.randn(other_temporal[:, :2].shape, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        base = G(z)
        assert (G(other_local) - base).abs().mean() > 1e-3
        assert (G(other_temporal) - base).abs().mean() > 1e-3
    with pytest.raises(VgtrajError, match=f"noise must be \\[batch, {G.z_channels}"):
        G(z[:, :2])
    with pytest.raises(VgtrajError, match="local_noise_block"):
        tiny_generator(local_noise=1, local_noise_block=6)
    plain = tiny_generator()
    assert plain.local is None and plain.z_channels == 2


def test_generator_gradients_reach_every_parameter():
    G = tiny_generator(16, 12).train()
    G(noise(G, 2, 4, 0)).square().mean().backward()
    missing = [n for n, p in G.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing


@pytest.mark.parametrize("synthesis", ["modulated", "batchnorm"])
def test_output_clamp_keeps_pixels_in_range_and_passes_gradients_through(synthesis):
    """With output_clamp, G's clips lie in [-1, 1] exactly where the unclamped network's do, and pixels
    past the range still get the gradient they would have had (straight through)."""
    kwargs = dict(synthesis=synthesis, rgb_gain=8.0) if synthesis == "modulated" else dict(synthesis=synthesis)
    free, clamped = tiny_generator(16, 12, **kwargs), tiny_generator(16, 12, output_clamp=True, **kwargs)
    if synthesis == "batchnorm":
        with torch.no_grad():
            for G in (free, clamped):
                G.to_rgb.weight.mul_(8.0)  # push some pixels past the range
    z = noise(free, 2, 4, 0)
    a, b = free(z), clamped(z)
    assert (a.abs() > 1).float().mean() > 0.05
    assert b.abs().max() <= 1.0 and torch.equal(b, a.clamp(-1, 1))
    grads = []
    for G in (free, clamped):
        G.zero_grad()
        (G(z) * torch.linspace(-1, 1, a.numel()).reshape(a.shape)).sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in G.parameters() if p.grad is not None]))
    assert torch.allclose(grads[0], grads[1])


def test_band_colours_are_the_hsv_formula_and_stay_inside_the_agent_band():
    coords = torch.randn(200, 3, 1) * 4
    rgb = ((band_to_rgb(coords)[..., 0] + 1) / 2).double()
    u = torch.sigmoid(coords[..., 0]).double()
    for i in range(len(rgb)):
        h, s, v = colorsys.rgb_to_hsv(*rgb[i].tolist())
        assert HUE_RANGE_DEG[0] - 1e-3 <= h * 360 <= HUE_RANGE_DEG[1] + 1e-3
        assert SAT_RANGE[0] - 1e-4 <= s <= SAT_RANGE[1] + 1e-4 and VAL_RANGE[0] - 1e-4 <= v <= VAL_RANGE[1] + 1e-4
        want = HUE_RANGE_DEG[0] + (HUE_RANGE_DEG[1] - HUE_RANGE_DEG[0]) * u[i, 0]
        assert abs(h * 360 - want) < 1e-3


def _layered_input(agent_logit=20.0, b=2, t=3, h=20, w=12):
    """Raw head channels: random band colours; a background ground with a lane in columns 0-1 and the ego
    in rows 16-18; the ground's layer everywhere but an 8x3 box per frame given to the agent layer (logit
    ``agent_logit`` against the ground's bias) and a 3x3 disc to the signal layer, whose yellow wins."""
    torch.manual_seed(0)
    out = torch.randn(b, 12, t, h, w)
    out[:, 0:3] = torch.tensor([0.0, -20.0, -20.0]).view(1, 3, 1, 1, 1)
    out[:, 0:3, :, :, 0:2] = torch.tensor([-20.0, 20.0, -20.0]).view(1, 3, 1, 1, 1)
    out[:, 0:3, :, 16:19, 4:7] = torch.tensor([-20.0, -20.0, 20.0]).view(1, 3, 1, 1, 1)
    out[:, 3:6] = torch.tensor([0.0, -20.0, -20.0]).view(1, 3, 1, 1, 1)
    out[:, 4, :, 6:14, 4:7] = agent_logit
    out[:, 5, :, 1:4, 8:11] = 20.0
    out[:, 9:12, :, 1:4, 8:11] = torch.tensor([0.0, 5.0, 0.0]).view(1, 3, 1, 1, 1)
    return out


@pytest.mark.parametrize("hard", [False, True])
def test_layered_head_paints_palette_ground_flat_band_agents_and_palette_signals(hard):
    """Inside the agent box every pixel shares nearly one band colour although the raw colour channels vary
    from pixel to pixel; the signal disc is the palette's yellow; the ground is the palette's background,
    lane grey and ego black where its logits say so."""
    out = _layered_input()
    frames = LayeredFrames(sigma=1.5, hard=hard, gain=1.0)(out)
    box = frames[:, :, :, 6:14, 4:7]
    raw = band_to_rgb(out[:, 6:9])[:, :, :, 6:14, 4:7]
    spread = lambda v: v.flatten(3).std(dim=3).mean()  # noqa: E731  colour spread within each frame's box
    assert spread(box) < 0.25 * spread(raw)
    colours = {k: uint8_to_pixels(torch.tensor(v)) for k, v in DEFAULT_PALETTE.items()}
    tol = dict(atol=1e-6 if hard else 0.05, rtol=0)
    at = lambda rows, cols: frames[:, :, :, rows, cols].permute(0, 2, 3, 4, 1)  # noqa: E731  [..., RGB]
    torch.testing.assert_close(at(slice(1, 4), slice(8, 11)), colours["yellow"].expand(2, 3, 3, 3, 3), **tol)
    torch.testing.assert_close(at(slice(None), slice(0, 2)), colours["lane"].expand(2, 3, 20, 2, 3), **tol)
    torch.testing.assert_close(at(slice(16, 19), slice(4, 7)), colours["ego"].expand(2, 3, 3, 3, 3), **tol)
    torch.testing.assert_close(at(slice(15, 20), slice(8, 12)), colours["background"].expand(2, 3, 5, 4, 3), **tol)


@pytest.mark.parametrize("synthesis", ["modulated", "batchnorm"])
def test_layered_head_gain_changes_how_fast_the_layers_learn_not_where_they_start(synthesis):
    """G divides the gained channels' initial weights by the gain, so a gain of 8 and of 1 draw the same
    first frames, while one step of Adam moves the layers' logits about eight times as far."""
    z = noise(tiny_generator(synthesis=synthesis, head="layered"), 2, 4, 0)
    frames, moved = [], []
    for gain in (1.0, 8.0):
        G = tiny_generator(synthesis=synthesis, head="layered", head_gain=gain)
        frames.append(G(z).detach())
        logits = {}
        G.layered.register_forward_hook(lambda m, i, o, store=logits: store.update(x=i[0][:, 3:6] * m.gain))
        G.train()
        before = (G(z), logits["x"].detach())[1]
        opt = torch.optim.Adam(G.to_rgb.parameters(), lr=1e-3)
        G(z)[:, 2].mean().backward()
        opt.step()
        G(z)
        moved.append((logits["x"] - before).abs().mean().item())
    torch.testing.assert_close(frames[0], frames[1], atol=1e-5, rtol=0)
    assert 5 < moved[1] / moved[0] < 12


def test_hard_layered_head_shows_the_likeliest_layer_and_passes_the_soft_gradient():
    """An agent logit of 4.5 against the ground's 4 is a blend in the soft head; the hard head paints the
    box in the shared colour itself, as a logit of 20 does, and still passes gradients to all 12 channels."""
    soft_in = _layered_input(agent_logit=4.5)
    blended = LayeredFrames(sigma=1.5, gain=1.0)(soft_in)
    crisp = LayeredFrames(sigma=1.5, hard=True, gain=1.0)(soft_in)
    sure = LayeredFrames(sigma=1.5, gain=1.0)(_layered_input(agent_logit=20.0))
    box = (slice(None), slice(None), slice(None), slice(6, 14), slice(4, 7))
    assert (blended[box] - sure[box]).abs().amax() > 0.1
    torch.testing.assert_close(crisp[box], sure[box], atol=2e-3, rtol=0)
    torch.manual_seed(1)
    raw = torch.randn(2, 12, 3, 20, 12, requires_grad=True)
    hard = LayeredFrames(sigma=1.5, hard=True, gain=1.0)(raw)
    (hard * torch.linspace(-1, 1, hard.numel()).reshape(hard.shape)).sum().backward()
    assert all(raw.grad[:, k].abs().sum() > 0 for k in range(12))
    with pytest.raises(ValueError, match="sigma"):
        LayeredFrames(sigma=0)
    with pytest.raises(VgtrajError, match="head"):
        tiny_generator(head="palette")


def test_layered_head_reads_back_the_categories_it_draws():
    """``categories`` of what the hard head paints is the argmax of ``log_categories``: the lane, the ego,
    the background, the agent box (a band colour, never a palette one) and the yellow disc; the soft
    probabilities over the seven categories sum to one."""
    head = LayeredFrames(sigma=1.5, hard=True, gain=1.0)
    out = _layered_input(agent_logit=20.0)
    log_p = head.log_categories(out)
    torch.testing.assert_close(log_p.logsumexp(dim=1), torch.zeros(2, 3, 20, 12), atol=1e-5, rtol=0)
    read = head.categories(head(out))
    assert torch.equal(read, log_p.argmax(dim=1))
    at = lambda name: CATEGORIES.index(name)  # noqa: E731
    assert (read[:, :, 6:14, 4:7] == at("agent")).all() and (read[:, :, 1:4, 8:11] == at("yellow")).all()
    assert (read[:, :, 16:19, 4:7] == at("ego")).all() and (read[:, :, :, 0:2] == at("lane")).all()
    assert (read[:, :, 15:20, 8:12] == at("background")).all()
    assert torch.equal(head.categories(head(out) + 0.015), read)  # a rounding off a palette colour is still it


def test_argmax_decoding_paints_the_samples_crisp_and_leaves_the_training_forward_soft():
    """``decode`` is the hard head for one call; under ``head_decode argmax`` the samples
    (``synthesize_chunks``) are decoded while G(z), what D and the pulls see, is the soft blend of a
    ``head_decode soft`` generator with the same weights; the option asks for the layered head."""
    out = _layered_input(agent_logit=4.5)
    soft_head = LayeredFrames(sigma=1.5, gain=1.0)
    assert torch.equal(soft_head(out, decode=True), LayeredFrames(sigma=1.5, hard=True, gain=1.0)(out))
    assert (soft_head(out, decode=True) - soft_head(out)).abs().amax() > 0.1
    soft, decoding = (tiny_generator(head="layered", head_decode=d, seed=2) for d in ("soft", "argmax"))
    z = noise(soft, 2, 8, 3)
    with torch.no_grad():
        sample = torch.cat(list(decoding.synthesize_chunks(z)), dim=2)
        assert torch.equal(decoding(z), soft(z)) and torch.equal(sample, soft(z, decode=True))
        assert torch.equal(torch.cat(list(soft.synthesize_chunks(z)), dim=2), soft(z))
        assert (sample - soft(z)).abs().amax() > 0.01
    read = soft.layered.categories(sample)  # every decoded pixel is a palette colour or an agent's
    palette = torch.cat([soft.layered.ground_colours, soft.layered.signal_colours])
    flat = sample.movedim(1, -1)[read != CATEGORIES.index("agent")]
    assert ((flat[:, None] - palette).abs().amax(-1).amin(-1) < 1e-6).all()
    for bad in (dict(head_decode="argmax"), dict(head="layered", head_decode="mode")):
        with pytest.raises(VgtrajError, match="head_decode"):
            tiny_generator(**bad)
    with pytest.raises(VgtrajError, match="head layered"):
        tiny_generator()(z, decode=True)


def test_generator_gives_categories_only_with_the_layered_head():
    """G(z, categories=True) is the same clip as G(z) plus [B, 7, T, H, W] log-probabilities; the RGB head
    has none to give and says what to set."""
    G = tiny_generator(head="layered").eval()
    z = noise(G, 2, 4, 0)
    video, log_p = G(z, categories=True)
    assert torch.equal(video, G(z)) and log_p.shape == (2, 7, *video.shape[2:])
    with pytest.raises(VgtrajError, match="head layered"):
        tiny_generator()(z, categories=True)


@pytest.mark.parametrize("square", [True, False])
@pytest.mark.parametrize("hw,frames,clip", [((96, 54), 16, 16), ((58, 32), 32, 32), ((32, 18), 16, 12)])
def test_discriminator_one_logit_per_clip(hw, frames, clip, square):
    torch.manual_seed(0)
    D = Discriminator(*hw, num_frames=frames, width_mult=1 / 16, square=square)
    video = torch.randn(3, 3, clip, *hw, requires_grad=True)
    logits = D(video)
    assert logits.shape == (3,) and torch.isfinite(logits).all()
    assert D.padded == ((max(hw),) * 2 if square else hw)
    (grad,) = torch.autograd.grad(logits[0], video)  # clip 0's logit sees clip 0 only
    assert grad[0].abs().sum() > 0 and not grad[1:].any()


@pytest.mark.parametrize("shape", [(2, 3, 16, 32, 18), (1, 2, 7, 9, 5), (2, 1, 8, 4, 4)])
@pytest.mark.parametrize("time", [False, True])
def test_downsample_fir_is_the_separable_1331_filter_with_stride_two(shape, time):
    """The slice-and-add filter equals a depthwise conv with the [1,3,3,1]/8 outer-product kernel."""
    from vgtraj.models.layers import downsample_fir

    x = torch.randn(shape, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    f = torch.tensor([1.0, 3.0, 3.0, 1.0], dtype=torch.float64) / 8
    ft = f if time else torch.ones(1, dtype=torch.float64)
    kernel = (ft[:, None, None] * f[None, :, None] * f[None, None, :])[None, None].expand(shape[1], 1, -1, -1, -1)
    want = F.conv3d(x, kernel, stride=(2 if time else 1, 2, 2), padding=(1 if time else 0, 1, 1), groups=shape[1])
    got = downsample_fir(x, time)
    assert got.shape == want.shape
    assert torch.allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("shape", [(1, 2, 6, 8, 6), (1, 1, 7, 9, 5), (2, 1, 4, 2, 3)])
@pytest.mark.parametrize("time", [False, True])
def test_downsample_fir_backward_is_its_adjoint_to_second_order(shape, time):
    """The written-out backward (and its own backward, which R1 runs) agrees with finite differences."""
    from vgtraj.models.layers import downsample_fir

    x = torch.randn(shape, dtype=torch.float64, generator=torch.Generator().manual_seed(0), requires_grad=True)
    assert torch.autograd.gradcheck(lambda v: downsample_fir(v, time), (x,))
    assert torch.autograd.gradgradcheck(lambda v: downsample_fir(v, time), (x,))


def test_downsample_fir_keeps_the_channels_last_layout_of_training():
    from vgtraj.models.layers import downsample_fir

    x = torch.randn(2, 4, 8, 8, 6).contiguous(memory_format=torch.channels_last_3d)
    assert downsample_fir(x, True).is_contiguous(memory_format=torch.channels_last_3d)


def test_discriminator_gradients_reach_every_parameter_and_input():
    torch.manual_seed(0)
    D = Discriminator(24, 14, num_frames=16, width_mult=1 / 16)
    video = torch.randn(2, 3, 16, 24, 14, requires_grad=True)
    grad_in, = torch.autograd.grad(D(video).sum(), video, create_graph=True)  # R1-style double backward
    (grad_in.square().sum() + D(video).sum()).backward()
    missing = [n for n, p in D.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing
    with pytest.raises(VgtrajError, match="expects"):
        D(torch.randn(1, 3, 16, 14, 24))


def test_full_width_parameter_counts_within_ten_percent_of_the_reference():
    """At the reference's 36×64 frame: G 83.2M, D 46.4M (LongVideoGAN's low-resolution network)."""
    torch.manual_seed(0)
    g, d = count_params(Generator(36, 64)), count_params(Discriminator(36, 64, 128))
    assert abs(g / 83.2e6 - 1) < 0.10
    assert abs(d / 46.4e6 - 1) < 0.10


@pytest.mark.parametrize("group", [0, 4])
def test_minibatch_std_lets_the_logit_see_its_group_and_flags_collapse(group):
    torch.manual_seed(0)
    D = Discriminator(32, 18, num_frames=16, width_mult=1 / 16, mbstd_group=group, square=False)
    video = torch.randn(4, 3, 16, 32, 18, requires_grad=True)
    (grad,) = torch.autograd.grad(D(video)[0], video)
    assert bool(grad[1:].abs().sum() > 0) == (group > 1)  # without it, clips never mix
    if group:
        from vgtraj.models.discriminator import minibatch_std

        x = torch.randn(4, 8, 2, 3, 2)
        assert torch.all(minibatch_std(x.clone()[:1].expand(4, -1, -1, -1, -1), 4)[:, -1] < 1e-3)
        assert torch.all(minibatch_std(x, 4)[:, -1] > 0.3)


@pytest.mark.slow
def test_full_width_generator_chunks_match_one_pass():
    torch.manual_seed(0)
    G = Generator(96, 54).eval()
    z = noise(G, 1, 40, 0)
    with torch.no_grad():
        full = G(z)
        chunked = torch.cat(list(G.synthesize_chunks(z, chunk_frames=32)), dim=2)
    assert full.shape == (1, 3, 40, 96, 54)
    assert 0.05 < full.std() < 1.0  # roughly [-1, 1] at initialisation
    torch.testing.assert_close(chunked, full, atol=1e-5, rtol=0)
