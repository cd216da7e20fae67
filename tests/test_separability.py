"""The separability check: a fresh D separates clips that differ and cannot separate clips that do not."""

from __future__ import annotations

import json

import numpy as np
from scipy.ndimage import uniform_filter
from test_training_fixtures import box_clip, trained_run
from torch import nn

from vgtraj.cli import main
from vgtraj.models import Discriminator
from vgtraj.training.separability import agent_sensitivity, erase_agents, fresh_d_accuracy, real_windows


def _boxes(n: int, seed: int) -> np.ndarray:
    return np.stack([box_clip(f"c{i}", 8, 16, 16, seed=seed + i).frames for i in range(n)])


def _tiny_d():  # the demo preset's D settings at 16x16x8
    return Discriminator(height=16, width=16, num_frames=8, width_mult=0.125, square=False, rgb_channels=128,
                         mbstd_group=4, epilogue_channels=512, dense_channels=512, epilogue_layers=2)


def test_a_fresh_d_tells_blurred_clips_from_sharp_ones_but_not_two_draws_of_one_distribution():
    real = _boxes(32, seed=0)
    soft = uniform_filter(real, size=(1, 1, 3, 3, 1))  # every edge softened, as a blurry generator draws them
    differ = fresh_d_accuracy(_tiny_d, real, soft, steps=60, batch=8, seed=0)
    same = fresh_d_accuracy(_tiny_d, real, _boxes(32, seed=1000), steps=60, batch=8, seed=0)
    assert differ["accuracy"] >= 0.9, differ
    assert same["accuracy"] <= 0.75, same
    assert differ["loss_last"] < differ["loss_first"] and differ["held_out"] == 32


def test_real_windows_keep_each_clip_on_one_side_of_the_split():
    clips = [np.full((12, 2, 2, 3), i, np.uint8) for i in range(10)]
    windows = real_windows(clips, frames=8, count=20, seed=3)
    assert windows.shape == (20, 8, 2, 2, 3)
    train, held_out = {int(w[0, 0, 0, 0]) for w in windows[:10]}, {int(w[0, 0, 0, 0]) for w in windows[10:]}
    assert train and held_out and not train & held_out


def test_bench_separability_reads_a_checkpoint_and_its_shards(tmp_path_factory, capsys):
    run = trained_run(tmp_path_factory.mktemp("training"))
    code = main(["bench", "separability", "--ckpt", str(run / "checkpoints" / "last.ckpt"),
                 "--real", str(run.parent / "shards"), "--num", "8", "--steps", "3", "--batch", "2", "--json"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0
    assert result["held_out"] == 8 and result["frames"] == 8 and result["iteration"] == 4
    assert 0.0 <= result["accuracy"] <= 1.0
    own = result["run_d_agents"]  # the box shards' boxes are agents: the run's own D is read on them
    assert own["windows_with_agents"] >= 1 and 0.0 <= own["erased_lower_share"] <= 1.0


PALETTE = {"background": [255, 255, 255], "lane": [200, 200, 200], "ego": [0, 0, 0], "red": [255, 0, 0]}


def _street(n: int, agent: bool) -> np.ndarray:
    """Windows [n,4,12,10,3]: white, a grey lane in columns 2-7, a black ego, a red signal, and (if
    ``agent``) a violet box inside the lane that moves down a row per frame."""
    w = np.full((n, 4, 12, 10, 3), 255, np.uint8)
    w[:, :, :, 2:8] = PALETTE["lane"]
    w[:, :, 8:10, 4:6] = PALETTE["ego"]
    w[:, :, 0, 9] = PALETTE["red"]
    if agent:
        for t in range(4):
            w[:, t, 1 + t:3 + t, 4:6] = (90, 50, 170)
    return w


class _Saturation(nn.Module):
    """A stand-in D whose score is the clip's colour saturation (max - min channel), times ``sign``."""

    def __init__(self, sign: float):
        super().__init__()
        self.sign = sign

    def forward(self, video):
        return self.sign * (video.amax(1) - video.amin(1)).mean(dim=(1, 2, 3))


def test_erase_agents_paints_the_agents_with_the_road_under_them_and_nothing_else():
    windows = np.concatenate([_street(2, agent=True), _street(1, agent=False)])
    erased, had = erase_agents(windows, PALETTE)
    assert had.tolist() == [True, True, False]
    assert np.array_equal(erased[:2], np.broadcast_to(_street(1, agent=False), erased[:2].shape))
    assert np.array_equal(erased[2], windows[2]) and erased.dtype == np.uint8


def test_specks_shrink_every_agent_to_a_square_of_its_colour_at_its_centre():
    """A 2x2 agent stays as it was; a 3x3 car becomes a 2x2 speck of its colour at its centre; everything
    else is the erased road."""
    windows = _street(1, agent=True)  # a 2x2 violet box moving down column 4-5
    windows[:, :, 9:12, 0:3] = (40, 160, 160)  # a parked 3x3 teal car, centre (10, 1)
    erased, _ = erase_agents(windows, PALETTE)
    specks, had = erase_agents(windows, PALETTE, specks=2)
    assert had.tolist() == [True]
    for t in range(4):
        violet = (slice(1 + t, 3 + t), slice(4, 6))
        assert (specks[0, t][violet] == (90, 50, 170)).all()
        assert (specks[0, t, 9:11, 0:2] == (40, 160, 160)).all()
        changed = (specks[0, t] != erased[0, t]).any(-1)
        assert changed.sum() == 8  # the two 2x2 squares, nothing else


def test_agent_sensitivity_tells_a_d_that_rewards_agents_from_one_that_counts_them_against_a_clip():
    real = np.concatenate([_street(6, agent=True), _street(2, agent=False)])
    rewarding_d = _Saturation(1.0).train()
    rewards = agent_sensitivity(rewarding_d, real, PALETTE, batch=4)
    assert rewarding_d.training  # read in eval mode, handed back in training mode (the callback reads mid-run)
    punishes = agent_sensitivity(_Saturation(-1.0), real, PALETTE, fake=real[:4], batch=4)
    assert rewards["windows_with_agents"] == 6 and rewards["erased_lower_share"] == 1.0
    assert rewards["d_real"] > rewards["d_real_agents_erased"]
    assert punishes["erased_lower_share"] == 0.0 and "d_generated" in punishes
