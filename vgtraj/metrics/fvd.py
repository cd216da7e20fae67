"""Fréchet Video Distance with the reference I3D TorchScript features.

The features come only from the user's ``i3d_torchscript.pt`` (the Kinetics-400 I3D used by
StyleGAN-V / LongVideoGAN); it cannot be downloaded here, so a missing file is a clear error rather
than a different network quietly standing in. Statistics are accumulated in float64 (Chan's merge,
no E[xxᵀ] - μμᵀ cancellation) and can be cached per dataset under a fingerprint.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import scipy.linalg
import torch

from vgtraj.errors import InputError, VgtrajError
from vgtraj.fileio import atomic_path
from vgtraj.models.generator import videos_to_uint8  # noqa: F401  (re-exported: FVD callers convert with it)

log = logging.getLogger(__name__)

I3D_HELP = ("FVD needs the I3D TorchScript weights 'i3d_torchscript.pt' (as distributed with StyleGAN-V); "
            "download them on a machine with internet access and pass their path")


def load_i3d(path, device=None) -> torch.jit.ScriptModule:
    """Load the I3D feature network from a TorchScript file, in eval mode."""
    path = Path(path)
    if not path.is_file():
        raise VgtrajError(f"I3D weights not found at {path}: {I3D_HELP}")
    try:
        model = torch.jit.load(str(path), map_location=device or "cpu")
    except Exception as exc:  # corrupt / not TorchScript: say which file, not a deep traceback
        raise InputError(path, f"not a loadable TorchScript module ({type(exc).__name__}: {exc})") from exc
    return model.eval()


def _model_device(model) -> torch.device:
    for tensor in list(model.parameters()) + list(model.buffers()):
        return tensor.device
    return torch.device("cpu")


def to_bcthw_uint8(videos, layout: str = "auto") -> torch.Tensor:
    """uint8 clips as [B,C,T,H,W]; ``layout`` 'BTHWC' (clip frames), 'BCTHW', or 'auto' by where C=3 is."""
    x = torch.from_numpy(np.ascontiguousarray(videos)) if isinstance(videos, np.ndarray) else videos
    if x.dtype != torch.uint8:
        raise VgtrajError(f"FVD expects uint8 frames, got {x.dtype} (convert [-1,1] videos with videos_to_uint8)")
    if x.ndim != 5:
        raise VgtrajError(f"FVD expects 5-D clips [B,T,H,W,C] or [B,C,T,H,W], got shape {tuple(x.shape)}")
    if layout == "auto":
        last, second = x.shape[-1] == 3, x.shape[1] == 3
        if last == second:
            raise VgtrajError(f"cannot tell the channel axis of shape {tuple(x.shape)}; pass layout=")
        layout = "BTHWC" if last else "BCTHW"
    if layout == "BTHWC":
        return x.permute(0, 4, 1, 2, 3)
    if layout == "BCTHW":
        return x
    raise ValueError(f"unknown layout {layout!r}")


@torch.no_grad()
def i3d_features(model, videos, batch: int = 16, layout: str = "auto") -> np.ndarray:
    """[N,400] float64 features, calling the model as the reference does (uint8 [B,C,T,H,W] in)."""
    x = to_bcthw_uint8(videos, layout)
    device = _model_device(model)
    out = []
    for i in range(0, x.shape[0], batch):
        clip = x[i: i + batch].to(device)
        feats = model(clip, rescale=True, resize=True, return_features=True)
        out.append(feats.detach().double().cpu().numpy().reshape(clip.shape[0], -1))
    return np.concatenate(out) if out else np.zeros((0, 0))


class FeatureStats:
    """Running mean and covariance of feature vectors (float64, mergeable batch by batch)."""

    def __init__(self, dim: int | None = None):
        self.n = 0
        self.dim = dim
        self._mean = None if dim is None else np.zeros(dim)
        self._m2 = None if dim is None else np.zeros((dim, dim))  # Σ (x-μ)(x-μ)ᵀ
        self.fingerprint: str | None = None

    def append(self, feats) -> FeatureStats:
        x = np.asarray(feats, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] == 0:
            raise VgtrajError(f"features must be a non-empty [N, D] array, got shape {x.shape}")
        if not np.isfinite(x).all():
            raise VgtrajError("features contain NaN or inf (check the clips and the I3D file)")
        if self.dim is None:
            self.dim = x.shape[1]
            self._mean, self._m2 = np.zeros(self.dim), np.zeros((self.dim, self.dim))
        elif x.shape[1] != self.dim:
            raise VgtrajError(f"features have {x.shape[1]} dims, these statistics have {self.dim}")
        nb, mb = x.shape[0], x.mean(axis=0)
        centred = x - mb
        m2b = centred.T @ centred
        total = self.n + nb
        delta = mb - self._mean
        self._m2 = self._m2 + m2b + np.outer(delta, delta) * (self.n * nb / total)
        self._mean = self._mean + delta * (nb / total)
        self.n = total
        return self

    @property
    def mean(self) -> np.ndarray:
        self._require(1)
        return self._mean.copy()

    @property
    def cov(self) -> np.ndarray:
        """Unbiased sample covariance (as np.cov)."""
        self._require(2)
        return self._m2 / (self.n - 1)

    def _require(self, count: int) -> None:
        if self.n < count:
            raise VgtrajError(f"FVD statistics need at least {count} clips, have {self.n}")

    def save(self, path, fingerprint: str | None = None) -> None:
        """Write an .npz atomically (tmp + rename)."""
        self._require(1)
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(tmp, n=self.n, mean=self._mean, m2=self._m2, fingerprint=fingerprint or self.fingerprint or "")

    @classmethod
    def load(cls, path) -> FeatureStats:
        try:
            with np.load(path, allow_pickle=False) as data:
                stats = cls(int(data["mean"].shape[0]))
                stats.n, stats._mean, stats._m2 = int(data["n"]), data["mean"], data["m2"]
                stats.fingerprint = str(data["fingerprint"]) or None
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(path, f"not a FeatureStats file ({exc})") from exc
        return stats

    @classmethod
    def load_cached(cls, path, fingerprint: str) -> FeatureStats | None:
        """Cached statistics if the file exists and was made from the same data; else None."""
        if not Path(path).is_file():
            return None
        try:
            stats = cls.load(path)
        except InputError as exc:
            log.warning("ignoring unreadable FVD cache: %s", exc)
            return None
        return stats if stats.fingerprint == fingerprint else None


def dataset_fingerprint(paths: Iterable, **params) -> str:
    """Short hash of the shard files (name, size, mtime) and the feature settings (clip length, I3D…)."""
    h = hashlib.sha256()
    for p in sorted(str(p) for p in paths):
        st = os.stat(p)
        h.update(f"{os.path.basename(p)}:{st.st_size}:{st.st_mtime_ns};".encode())
    h.update(json.dumps(params, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def frechet_distance(mu1, sigma1, mu2, sigma2) -> float:
    """d² = |μ1-μ2|² + tr(Σ1 + Σ2 - 2 (Σ1 Σ2)^½), in float64."""
    mu1, mu2 = np.atleast_1d(np.asarray(mu1, np.float64)), np.atleast_1d(np.asarray(mu2, np.float64))
    s1, s2 = np.atleast_2d(np.asarray(sigma1, np.float64)), np.atleast_2d(np.asarray(sigma2, np.float64))
    if mu1.shape != mu2.shape or s1.shape != s2.shape or s1.shape != (mu1.size, mu1.size):
        raise VgtrajError(f"mismatched Gaussian shapes: {mu1.shape}, {s1.shape} vs {mu2.shape}, {s2.shape}")
    with warnings.catch_warnings():  # singular products (fewer clips than dims) are handled below
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        covmean = scipy.linalg.sqrtm(s1 @ s2)
        if not np.isfinite(covmean).all():  # nudge both covariances off singularity
            eps = 1e-6 * np.eye(s1.shape[0])
            covmean = scipy.linalg.sqrtm((s1 + eps) @ (s2 + eps))
    if np.iscomplexobj(covmean):
        imag = np.abs(covmean.imag).max()
        if imag > 1e-3 * max(1.0, np.abs(covmean.real).max()):
            log.warning("FVD: matrix square root has a large imaginary part (%.3g); too few clips?", imag)
        covmean = covmean.real
    diff = mu1 - mu2
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def fvd(real_feats, fake_feats) -> float:
    """FVD between two feature sets (arrays [N,D] or FeatureStats)."""
    real = real_feats if isinstance(real_feats, FeatureStats) else FeatureStats().append(real_feats)
    fake = fake_feats if isinstance(fake_feats, FeatureStats) else FeatureStats().append(fake_feats)
    return frechet_distance(real.mean, real.cov, fake.mean, fake.cov)
