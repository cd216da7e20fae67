"""FVD: Fréchet distance against closed forms, running statistics, the TorchScript loading path."""

import numpy as np
import pytest
import torch

from vgtraj.errors import InputError, VgtrajError
from vgtraj.metrics.fvd import (
    FeatureStats,
    dataset_fingerprint,
    frechet_distance,
    fvd,
    i3d_features,
    load_i3d,
    videos_to_uint8,
)


class FakeI3D(torch.nn.Module):
    """Stands in for i3d_torchscript.pt: same call signature, insists on the reference's arguments."""

    def __init__(self):
        super().__init__()
        self.proj = torch.nn.Linear(6, 5)

    def forward(self, x: torch.Tensor, rescale: bool = False, resize: bool = False,
                return_features: bool = False) -> torch.Tensor:
        if x.dtype != torch.uint8 or x.shape[1] != 3:
            raise RuntimeError("expects uint8 [B,3,T,H,W]")
        if not (rescale and resize and return_features):
            raise RuntimeError("call with rescale=True, resize=True, return_features=True")
        v = x.float() / 127.5 - 1.0
        stats = torch.cat([v.mean(dim=(2, 3, 4)), v[:, :, 1:].sub(v[:, :, :-1]).abs().mean(dim=(2, 3, 4))], 1)
        return self.proj(stats)


@pytest.fixture(scope="module")
def i3d_path(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("i3d") / "i3d_torchscript.pt"
    torch.jit.script(FakeI3D()).save(str(path))
    return path


def diagonal_closed_form(mu1, var1, mu2, var2):
    return np.sum((mu1 - mu2) ** 2) + np.sum(var1 + var2 - 2 * np.sqrt(var1 * var2))


def test_frechet_distance_matches_closed_form_for_diagonal_gaussians():
    rng = np.random.default_rng(0)
    mu1, mu2 = rng.normal(size=6), rng.normal(size=6)
    var1, var2 = rng.uniform(0.1, 3, 6), rng.uniform(0.1, 3, 6)
    expected = diagonal_closed_form(mu1, var1, mu2, var2)
    assert frechet_distance(mu1, np.diag(var1), mu2, np.diag(var2)) == pytest.approx(expected, rel=1e-9)
    # the same pair in a rotated basis (full, non-diagonal covariances) has the same distance
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    rotated = frechet_distance(q @ mu1, q @ np.diag(var1) @ q.T, q @ mu2, q @ np.diag(var2) @ q.T)
    assert rotated == pytest.approx(expected, rel=1e-7)
    assert frechet_distance(mu1, np.diag(var1), mu1, np.diag(var1)) == pytest.approx(0, abs=1e-9)


def test_frechet_distance_survives_singular_covariances():
    s = np.diag([1.0, 0.0, 0.0])
    assert frechet_distance(np.zeros(3), s, np.ones(3), s) == pytest.approx(3.0, abs=1e-4)
    with pytest.raises(VgtrajError, match="mismatched"):
        frechet_distance(np.zeros(3), s, np.zeros(2), np.eye(2))


def test_feature_stats_merge_equals_numpy_and_fvd_of_samples_converges():
    rng = np.random.default_rng(1)
    x = rng.normal(loc=100.0, size=(500, 4))  # large mean: naive E[xx]-μμ would lose precision
    stats = FeatureStats()
    for part in np.array_split(x, 7):
        stats.append(part)
    np.testing.assert_allclose(stats.mean, x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(stats.cov, np.cov(x, rowvar=False), rtol=1e-10, atol=1e-12)
    a = rng.normal(0.0, 1.0, size=(20000, 3))
    b = rng.normal(0.5, 2.0, size=(20000, 3))
    assert fvd(a, b) == pytest.approx(diagonal_closed_form(np.zeros(3), np.ones(3), np.full(3, .5), np.full(3, 4.)),
                                      rel=0.03)
    with pytest.raises(VgtrajError, match="NaN"):
        FeatureStats().append(np.array([[np.nan, 1.0]]))
    with pytest.raises(VgtrajError, match="at least 2"):
        fvd(a[:1], b)


def test_feature_stats_cache_roundtrip_keyed_by_fingerprint(tmp_path):
    shard = tmp_path / "real-000000.tar"
    shard.write_bytes(b"x" * 10)
    key = dataset_fingerprint([shard], frames=16, i3d="i3d_torchscript.pt")
    assert key != dataset_fingerprint([shard], frames=128, i3d="i3d_torchscript.pt")
    stats = FeatureStats().append(np.random.default_rng(2).normal(size=(10, 3)))
    path = tmp_path / "cache" / "real_stats.npz"
    stats.save(path, fingerprint=key)
    loaded = FeatureStats.load_cached(path, key)
    assert loaded is not None and loaded.n == 10
    np.testing.assert_array_equal(loaded.cov, stats.cov)
    assert FeatureStats.load_cached(path, "another-dataset") is None
    assert FeatureStats.load_cached(tmp_path / "missing.npz", key) is None
    shard.write_bytes(b"x" * 11)  # the dataset changed: a new fingerprint
    assert dataset_fingerprint([shard], frames=16, i3d="i3d_torchscript.pt") != key


def test_missing_or_corrupt_i3d_is_a_clear_error(tmp_path):
    with pytest.raises(VgtrajError, match="i3d_torchscript.pt"):
        load_i3d(tmp_path / "nope" / "i3d_torchscript.pt")
    bad = tmp_path / "i3d_torchscript.pt"
    bad.write_bytes(b"not a torchscript archive")
    with pytest.raises(InputError, match=str(bad)):
        load_i3d(bad)


def test_i3d_features_through_torchscript_any_layout_and_batch(i3d_path):
    model = load_i3d(i3d_path)
    clips = np.random.default_rng(3).integers(0, 256, size=(5, 4, 8, 6, 3), dtype=np.uint8)  # [B,T,H,W,C]
    feats = i3d_features(model, clips, batch=2)
    assert feats.shape == (5, 5) and feats.dtype == np.float64
    bcthw = torch.from_numpy(clips).permute(0, 4, 1, 2, 3).contiguous()
    np.testing.assert_allclose(i3d_features(model, bcthw, batch=5), feats, atol=1e-6)
    eager = FakeI3D()
    eager.load_state_dict(model.state_dict())
    np.testing.assert_allclose(eager(bcthw, True, True, True).detach().numpy(), feats, atol=1e-5)
    with pytest.raises(VgtrajError, match="uint8"):
        i3d_features(model, clips.astype(np.float32))
    video = torch.tensor([-1.0, 0.0, 1.0])
    assert videos_to_uint8(video).tolist() == [0, 128, 255]
