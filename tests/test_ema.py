"""G_ema: the half-life / ramp-up schedule and the parameter + buffer averaging."""

import pytest
import torch
from torch import nn

from vgtraj.training.ema import ema_beta, update_ema


def test_half_life_is_measured_in_clips():
    # after half_life_kimg*1000 clips the old weights keep exactly half their weight, whatever the batch
    for batch in (4, 8, 64):
        beta = ema_beta(batch, nimg=10**9, half_life_kimg=10.0, rampup_kimg=None)
        assert beta ** (10_000 / batch) == pytest.approx(0.5, rel=1e-9)


def test_rampup_starts_as_copy_and_grows_linearly():
    assert ema_beta(8, nimg=0, half_life_kimg=10.0, rampup_kimg=100.0) == 0.0  # copy G at the start
    half = ema_beta(8, nimg=50_000, half_life_kimg=10.0, rampup_kimg=100.0)  # effective half-life 5 kimg
    assert half == pytest.approx(0.5 ** (8 / 5000))
    assert ema_beta(8, nimg=200_000, half_life_kimg=10.0, rampup_kimg=100.0) == pytest.approx(0.5 ** (8 / 10_000))


class Tiny(nn.Module):
    def __init__(self, value: float):
        super().__init__()
        self.w = nn.Parameter(torch.full((3,), value))
        self.register_buffer("running", torch.full((2,), value))
        self.register_buffer("count", torch.tensor(int(value)))


def test_update_ema_lerps_params_and_float_buffers_copies_integers():
    ema, model = Tiny(0.0), Tiny(4.0)
    update_ema(ema, model, beta=0.75)
    assert torch.allclose(ema.w, torch.full((3,), 1.0))  # 0.75*0 + 0.25*4
    assert torch.allclose(ema.running, torch.full((2,), 1.0))
    assert int(ema.count) == 4
    assert not ema.w.requires_grad or ema.w.grad is None
    update_ema(ema, model, beta=0.0)
    assert torch.equal(ema.w, model.w.detach())
