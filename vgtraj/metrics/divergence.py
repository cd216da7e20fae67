"""Numbers for the real-vs-generated comparison: JSD on fixed bins, Wasserstein-1, KS, and their floors.

- JSD uses log base ``jsd_base`` (default 2, so 0 ≤ JSD ≤ 1) on the fixed bins of ``conf/eval/*.yaml``;
  values outside a feature's range go into its first/last bin.
- W1 is on the raw samples, in the feature's unit (``scipy.stats.wasserstein_distance``).
- The floor is the same divergence between two disjoint random halves of the *real* clips, repeated
  ``bootstrap`` times: its median is ``jsd_floor`` and its quantiles ``jsd_floor_interval``. Halves hold
  half the data, so the floor slightly overstates the noise of a full-size comparison; it is a floor to
  beat, not an exact null. ``jsd_interval`` resamples the clips of both sets with replacement.
- ``likelihood`` follows the WOSAC recipe on the same bins: exp(mean log p) of the real values under the
  generated histogram (pseudocount 0.1); 1 is perfect, higher is better (unlike the divergences).
- A feature without samples on one side gives ``null`` and a ``reason``, never NaN.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.distance import jensenshannon
from scipy.stats import ks_2samp, wasserstein_distance

from vgtraj.errors import InputError
from vgtraj.metrics.scene_stats import FEATURES, SceneStats

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "conf" / "eval" / "default.yaml"


def load_config(path: str | Path | None = None) -> dict:
    """The evaluation config (bins per feature); every feature of FEATURES must have bins."""
    path = Path(path or DEFAULT_CONFIG)
    try:
        config = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read the evaluation config: {exc}") from None
    features = (config or {}).get("features") or {}
    missing = [f for f in FEATURES if f not in features]
    if missing:
        raise InputError(path, f"no bins for feature(s) {', '.join(missing)} under 'features:'")
    for name, spec in features.items():
        if not (float(spec["hi"]) > float(spec["lo"]) and int(spec["bins"]) > 0):
            raise InputError(path, f"feature {name}: need hi > lo and bins > 0, got {spec}")
    return config


def bin_edges(spec: dict) -> np.ndarray:
    return np.linspace(float(spec["lo"]), float(spec["hi"]), int(spec["bins"]) + 1)


def bin_index(values: np.ndarray, spec: dict) -> np.ndarray:
    """The fixed bin of every value; out-of-range values go to the end bins."""
    return np.clip(np.searchsorted(bin_edges(spec), values, side="right") - 1, 0, int(spec["bins"]) - 1)


def histogram(values: np.ndarray, spec: dict) -> np.ndarray:
    """Counts on the feature's fixed bins, out-of-range values clipped into the end bins."""
    return np.bincount(bin_index(values, spec), minlength=int(spec["bins"])).astype(np.float64)


def likelihood(real: np.ndarray, generated: np.ndarray, spec: dict, pseudocount: float = 0.1) -> float:
    """WOSAC-style score: exp(mean log-probability of each real value's bin under the generated histogram)."""
    p = histogram(generated, spec) + pseudocount
    return float(np.exp(np.mean(np.log(p[bin_index(real, spec)] / p.sum()))))


def jsd(p: np.ndarray, q: np.ndarray, base: float = 2.0) -> float:
    """Jensen–Shannon divergence of two count vectors (scipy returns its square root, the distance)."""
    return float(jensenshannon(p, q, base=base) ** 2)


def _clip_histograms(stats: SceneStats, name: str, spec: dict) -> tuple[np.ndarray, np.ndarray]:
    """[clips, bins] counts per clip, and the clip index of every sample."""
    code = {k: i for i, k in enumerate(stats.clips)}
    sample_clip = np.array([code[c] for c in stats.sample_clips[name]], np.int64)
    hist = np.zeros((len(stats.clips), int(spec["bins"])))
    np.add.at(hist, (sample_clip, bin_index(stats.samples[name], spec)), 1.0)
    return hist, sample_clip


def _w1_split(x_sorted: np.ndarray, in_a: np.ndarray) -> np.ndarray:
    """W1 (∫|F_a − F_b| dx) between the two halves of one sorted sample, per row of the mask in_a [R,n].

    With b the complement of a, F_a − F_b = c·(1/n_a + 1/n_b) − k/n_b (c: running count of a, k: rank),
    so one cumulative sum per split is enough.
    """
    c = np.cumsum(in_a, axis=1, dtype=np.float64)
    na = c[:, -1:]
    nb = in_a.shape[1] - na
    c *= 1.0 / na + 1.0 / nb
    c -= np.arange(1, in_a.shape[1] + 1) / nb
    np.abs(c, out=c)
    return c[:, :-1] @ np.diff(x_sorted)


def _quantiles(values, q) -> list[float]:
    return [float(v) for v in np.quantile(values, q)]


def compare_feature(
    real: SceneStats, gen: SceneStats, name: str, config: dict, rng: np.random.Generator
) -> dict:
    spec = config["features"][name]
    base = float(config.get("jsd_base", 2))
    reps = int(config.get("bootstrap", 200))
    q = [float(v) for v in config.get("interval", [0.05, 0.95])]
    r, g = real.samples[name], gen.samples[name]
    out = {
        "n_real": int(len(r)),
        "n_generated": int(len(g)),
        "jsd": None,
        "w1": None,
        "ks": None,
        "likelihood": None,
        "jsd_interval": None,
        "jsd_floor": None,
        "jsd_floor_interval": None,
        "w1_floor": None,
        "w1_floor_interval": None,
        "above_floor": None,
        "reason": None,
    }
    hr, rclip = _clip_histograms(real, name, spec)
    has_real = np.nonzero(hr.sum(1) > 0)[0]
    if len(has_real) >= 2 and reps > 0:
        # random disjoint halves of the real clips that have samples
        half = np.zeros((reps, len(real.clips)), bool)
        for b in range(reps):
            half[b, rng.permutation(has_real)[: len(has_real) // 2]] = True
        a, rest = half[:, has_real] @ hr[has_real], (~half[:, has_real]) @ hr[has_real]
        floors = [jsd(x, y, base) for x, y in zip(a, rest)]
        order = np.argsort(r, kind="stable")
        w1s = np.concatenate(
            [_w1_split(r[order], half[k : k + 16, rclip[order]]) for k in range(0, reps, 16)]
        )
        out.update(
            jsd_floor=float(np.median(floors)),
            jsd_floor_interval=_quantiles(floors, q),
            w1_floor=float(np.median(w1s)),
            w1_floor_interval=_quantiles(w1s, q),
        )
    else:
        out["reason"] = f"floor needs real samples in ≥ 2 clips, found {len(has_real)}"
    if not len(r) or not len(g):
        side = "real" if not len(r) else "generated"
        out["reason"] = f"no {side} samples (e.g. no lights or no crowded frames detected)"
        return out
    out["jsd"] = jsd(histogram(r, spec), histogram(g, spec), base)
    out["w1"] = float(wasserstein_distance(r, g))
    out["ks"] = float(ks_2samp(r, g).statistic)
    out["likelihood"] = likelihood(r, g, spec)
    if reps > 0:
        out["jsd_interval"] = _bootstrap_jsd(real, gen, name, spec, base, reps, q, rng)
    if out["jsd_floor_interval"] is not None:
        out["above_floor"] = bool(out["jsd"] > out["jsd_floor_interval"][1])
    return out


def _bootstrap_jsd(real, gen, name, spec, base, reps, q, rng) -> list[float]:
    """Interval of JSD(real, generated) when the clips of both sets are resampled with replacement."""
    hr, _ = _clip_histograms(real, name, spec)
    hg, _ = _clip_histograms(gen, name, spec)
    wr = rng.multinomial(len(real.clips), np.full(len(real.clips), 1 / len(real.clips)), size=reps)
    wg = rng.multinomial(len(gen.clips), np.full(len(gen.clips), 1 / len(gen.clips)), size=reps)
    values = [jsd(x, y, base) for x, y in zip(wr @ hr, wg @ hg) if x.sum() > 0 and y.sum() > 0]
    return _quantiles(values, q) if values else None


def compare(real: SceneStats, gen: SceneStats, config: dict) -> dict:
    """Every feature's numbers plus means over the features that have them."""
    rng = np.random.default_rng(int(config.get("seed", 0)))
    features = {name: compare_feature(real, gen, name, config, rng) for name in FEATURES}
    scored = [f for f in features.values() if f["jsd"] is not None]
    floored = [f for f in scored if f["jsd_floor"] is not None]
    return {
        "features": features,
        "mean_jsd": float(np.mean([f["jsd"] for f in scored])) if scored else None,
        "mean_jsd_floor": float(np.mean([f["jsd_floor"] for f in floored])) if floored else None,
        "features_above_floor": sum(bool(f["above_floor"]) for f in scored),
        "jsd_base": float(config.get("jsd_base", 2)),
    }


def binned_pdfs(stats: SceneStats, config: dict) -> dict[str, dict]:
    """Per feature: bin edges and the probability density on them (zeros when empty)."""
    out = {}
    for name in FEATURES:
        spec = config["features"][name]
        edges = bin_edges(spec)
        counts = histogram(stats.samples[name], spec)
        total = counts.sum()
        density = counts / (total * np.diff(edges)) if total else counts
        out[name] = {"edges": edges, "density": density, "n": int(total)}
    return out


def summary_table(result: dict, config: dict) -> str:
    """A markdown table of every feature: sample counts, JSD with interval, floor, W1, verdict."""

    def fmt(v, iv=None):
        if v is None:
            return "–"
        return f"{v:.3f}" + (f" [{iv[0]:.3f}, {iv[1]:.3f}]" if iv else "")

    lines = [
        "| feature | n real | n gen | JSD | JSD floor | W1 | W1 floor | vs floor |",
        "|---|---:|---:|---|---|---:|---:|---|",
    ]
    for name, f in result["features"].items():
        unit = config["features"][name].get("unit", "")
        verdict = "–" if f["above_floor"] is None else ("above" if f["above_floor"] else "within")
        if f["reason"] and f["jsd"] is None:
            verdict = f["reason"]
        lines.append(
            f"| {name} | {f['n_real']} | {f['n_generated']} | {fmt(f['jsd'], f['jsd_interval'])} | "
            f"{fmt(f['jsd_floor'], f['jsd_floor_interval'])} | {fmt(f['w1'])} {unit} | "
            f"{fmt(f['w1_floor'])} | {verdict} |"
        )
    return "\n".join(lines)
