"""Discriminator augmentation: shape, per-clip draws shared by frames, determinism, no flip by default."""

import pytest
import torch

from vgtraj.models import AugmentConfig, augment_video

OFF = dict(color=False, translation=0.0, cutout=0.0, time_stretch=False)


def gen(seed):
    return torch.Generator().manual_seed(seed)


def static_video(b=4, t=6, h=12, w=8, seed=0):
    frame = torch.rand(b, 3, 1, h, w, generator=gen(seed)) * 2 - 1
    return frame.expand(-1, -1, t, -1, -1).contiguous()


def test_shape_kept_and_deterministic_per_generator():
    x = torch.rand(3, 3, 10, 16, 10, generator=gen(0)) * 2 - 1
    a = augment_video(x, AugmentConfig(), generator=gen(1))
    b = augment_video(x, AugmentConfig(), generator=gen(1))
    c = augment_video(x, AugmentConfig(), generator=gen(2))
    assert a.shape == x.shape and a.dtype == x.dtype
    assert torch.equal(a, b)
    assert (a - c).abs().mean() > 1e-3


def test_one_draw_per_clip_shared_by_all_frames():
    x = static_video()
    y = augment_video(x, AugmentConfig(time_stretch=False), generator=gen(3))
    assert torch.allclose(y, y[:, :, :1].expand_as(y))  # still static: no per-frame draws
    assert not torch.allclose(y[0], y[1] * 0 + y[0].mean())  # but clips changed


def test_no_flip_by_default_and_flip_only_when_configured():
    x = torch.rand(16, 3, 2, 6, 5, generator=gen(0))
    assert AugmentConfig().flip is False
    assert torch.equal(augment_video(x, AugmentConfig(**OFF), generator=gen(1)), x)
    y = augment_video(x, AugmentConfig(**OFF, flip=True), generator=gen(1))
    flipped = [bool(torch.equal(y[i], x[i].flip(-1))) for i in range(16)]
    kept = [bool(torch.equal(y[i], x[i])) for i in range(16)]
    assert all(f or k for f, k in zip(flipped, kept)) and any(flipped) and any(kept)


def test_translation_moves_content_by_at_most_the_limit():
    x = torch.zeros(8, 1, 2, 20, 10)
    x[:, :, :, 10, 5] = 1.0
    y = augment_video(x, AugmentConfig(**{**OFF, "translation": 0.1}), generator=gen(4))  # ≤ 2 px
    for clip in y:
        rows, cols = torch.nonzero(clip[0, 0], as_tuple=True)
        assert len(rows) == 1 and abs(rows.item() - 10) <= 2 and abs(cols.item() - 5) <= 2
        assert torch.equal(clip[0, 0], clip[0, 1])
    assert len({tuple(torch.nonzero(c[0, 0]).tolist()[0]) for c in y}) > 1


def test_cutout_zeroes_one_rectangle_per_clip():
    x = torch.ones(6, 3, 4, 20, 12)
    y = augment_video(x, AugmentConfig(**{**OFF, "cutout": 0.5}), generator=gen(5))
    for clip in y:
        hole = clip[0, 0] == 0
        rows, cols = torch.nonzero(hole, as_tuple=True)
        assert 0 < hole.sum() <= 10 * 6
        assert hole.sum() == (rows.max() - rows.min() + 1) * (cols.max() - cols.min() + 1)  # a rectangle
        assert torch.equal(clip[:, :1].expand_as(clip), clip)  # same in every frame and channel


def test_time_stretch_resamples_time_within_speed_range():
    t = 32
    ramp = torch.arange(t, dtype=torch.float32).view(1, 1, t, 1, 1).expand(64, 1, t, 2, 2).contiguous()
    y = augment_video(ramp, AugmentConfig(**{**OFF, "time_stretch": True}), generator=gen(6))[:, 0, :, 0, 0]
    steps = y[:, 1:] - y[:, :-1]
    assert (steps >= -1e-5).all()  # time runs forward
    inside = (y[:, :-1] > 0) & (y[:, 1:] < t - 1)  # steps touching the edge padding are partial
    moving = steps[inside]
    assert moving.min() >= 0.5 - 1e-4 and moving.max() <= 2.0 + 1e-4
    assert moving.min() < 0.8 and moving.max() > 1.3  # both slow-down and speed-up drawn
    assert (y >= 0).all() and (y <= t - 1).all()


@pytest.mark.parametrize("config", [AugmentConfig(), AugmentConfig(flip=True, translation=0.25)])
def test_differentiable_for_r1(config):
    x = (torch.rand(2, 3, 8, 12, 8, generator=gen(0)) * 2 - 1).requires_grad_(True)
    y = augment_video(x, config, generator=gen(7))
    grad, = torch.autograd.grad(y.square().sum(), x, create_graph=True)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    grad.sum().backward()  # double backward works too


def test_blur_keeps_mass_spreads_edges_and_is_off_at_zero():
    from vgtraj.models.augment import blur_video

    x = torch.zeros(2, 3, 4, 40, 30)
    x[..., 15:25, 10:20] = 1.0  # a box well inside the frame
    assert blur_video(x, 0.0) is x
    y = blur_video(x, 2.0)
    assert y.shape == x.shape
    assert torch.allclose(y.sum(dim=(-2, -1)), x.sum(dim=(-2, -1)), rtol=1e-4)  # mass kept
    assert y.max() < 1.0 and y[..., 14, 15].min() > 0.05  # edge softened, spilled outside the box
    assert torch.equal(y[0], y[1]) and torch.allclose(y[:, :, 0], y[:, :, 3])  # no mixing across clips/frames
    v = x.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(blur_video(v, 1.5)[..., 0, 0].sum(), v)
    assert grad[..., 0, 0].sum() > 0 and grad[..., 20, 15].abs().sum() == 0  # local, differentiable
    edge = torch.zeros(1, 1, 1, 12, 12)
    edge[..., :4, :4] = 1.0  # a box in the corner: zeros outside the frame take some of its mass
    kept = blur_video(edge, 1.5, radius=2, padding="constant")
    assert kept.sum() < 0.95 * edge.sum() and kept[..., 6, 6] == 0 and kept[..., 5, 3] > 0  # 2 px reach
