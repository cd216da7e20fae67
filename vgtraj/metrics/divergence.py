"""Numbers for the real-vs-generated comparison: JSD on fixed bins, Wasserstein-1, KS, and their floors.

- JSD uses log base ``jsd_base`` (default 2, so 0 ≤ JSD ≤ 1) on the fixed bins of ``conf/eval/*.yaml``;
  values outside a feature's range go into its first/last bin.
- W1 is on the raw samples, in the feature's unit (``scipy.stats.wasserstein_distance``).
- Absent means worst: a feature with samples on one side and none on the other gets the largest JSD
  (1 in base 2) and counts as above its floor, in ``mean_jsd`` and ``features_above_floor`` alike, so a
  generator cannot improve its score by not drawing something. Only a feature with no samples on
  either side is left out (``reason`` says so).
- The floor is the same divergence between real clips and other real clips *at the generated sample
  size*: ``floor_splits`` times, a random set of as many real clips as there are generated ones
  (at most half the real clips) against the remaining real clips, whole split groups at a time (a
  window and its turn repeats are never on both sides). ``jsd_floor`` is its median,
  ``jsd_floor_interval`` its quantiles; ``floor_clips`` the two (median) sizes. ``above_floor``: the JSD exceeds
  the floor's upper quantile (a one-sided test at that level against "as good as more real data").
- ``jsd_interval`` is a bootstrap: the clips of both sets resampled with replacement, ``bootstrap`` times.
  Resampling only adds histogram noise, and JSD is biased upwards by noise, so the interval sits above
  the point estimate (the point may even lie below it): read it as the spread, not as a centred range.
- ``likelihood`` follows the WOSAC recipe on the same bins: exp(mean log p) of the real values under the
  generated histogram (pseudocount 0.1); 1 is perfect, higher is better (unlike the divergences).
- ``config_hash`` (of the evaluation config) and ``feature_version`` make runs comparable or not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.distance import jensenshannon
from scipy.stats import ks_2samp, wasserstein_distance

from vgtraj.errors import InputError
from vgtraj.metrics.scene_stats import EXTRA_FEATURES, FEATURE_VERSION, FEATURES, SceneStats
from vgtraj.presets import preset_dir, preset_file

DEFAULT_CONFIG = preset_dir("eval") / "default.yaml"


def load_config(path: str | Path | None = None) -> dict:
    """The evaluation config (bins per feature); every feature of FEATURES must have bins."""
    path = preset_file("eval", path) if path else DEFAULT_CONFIG  # a name (``default``) or a YAML path
    try:
        config = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read the evaluation config: {exc}") from None
    features = (config or {}).get("features") or {}
    missing = [f for f in (*FEATURES, *EXTRA_FEATURES) if f not in features]
    if missing:
        raise InputError(path, f"no bins for feature(s) {', '.join(missing)} under 'features:'")
    for name, spec in features.items():
        if not (float(spec["hi"]) > float(spec["lo"]) and int(spec["bins"]) > 0):
            raise InputError(path, f"feature {name}: need hi > lo and bins > 0, got {spec}")
    return config


def config_hash(config: dict) -> str:
    """A short hash of the evaluation config (bins, floors, stats parameters) and the feature version."""
    import hashlib
    import json

    text = json.dumps({"config": config, "feature_version": FEATURE_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def max_jsd(base: float) -> float:
    """The largest JSD in log base ``base`` (disjoint distributions): log_base(2)."""
    return float(np.log(2) / np.log(base))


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
    sample_clip = np.array([code[c] for c in stats.sample_clips.get(name, ())], np.int64)
    hist = np.zeros((len(stats.clips), int(spec["bins"])))
    np.add.at(hist, (sample_clip, bin_index(stats.samples.get(name, np.zeros(0)), spec)), 1.0)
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
    splits = int(config.get("floor_splits", 200))
    q = [float(v) for v in config.get("interval", [0.05, 0.95])]
    r, g = real.samples.get(name, np.zeros(0)), gen.samples.get(name, np.zeros(0))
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
        "floor_clips": None,
        "above_floor": None,
        "reason": None,
    }
    out.update(_floor(real, name, spec, base, splits, len(gen.clips), q, rng))
    if not len(r) and not len(g):
        out["reason"] = "no samples on either side (e.g. no lights anywhere): not compared"
        return out
    if not len(r) or not len(g):
        side = "real" if not len(r) else "generated"
        out.update(jsd=max_jsd(base), above_floor=True,
                   reason=f"no {side} samples: scored as the worst (largest JSD)")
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


def _floor(real: SceneStats, name: str, spec: dict, base: float, splits: int, n_gen: int, q, rng) -> dict:
    """Real vs real at the generated sample size: ``n_gen`` real clips (at most half) against the rest.

    Clips of one split group (a window and its turn repeats or duplicates) go to the same side: a copy
    on both sides would make real data look more like itself than it is. The picked side is then whole
    groups in random order while they fit in ``n_gen`` clips (at least one group)."""
    n = len(real.clips)
    k = min(int(n_gen), n // 2)
    if k < 1 or splits <= 0:
        return {"reason": f"floor needs >= 2 real clips and >= 1 generated clip, found {n} and {n_gen}"}
    if real.clip_groups is not None and len(set(real.clip_groups)) < 2:
        return {"reason": f"floor needs >= 2 split groups of real clips, found 1 in {n} clips"}
    hr, rclip = _clip_histograms(real, name, spec)
    pick = _floor_picks(real.clip_groups, n, k, splits, rng)
    a, rest = pick @ hr, (~pick) @ hr
    m = int(np.median(pick.sum(1)))  # k, or about k when whole groups are picked
    usable = (a.sum(1) > 0) & (rest.sum(1) > 0)
    if not usable.any():
        return {"floor_clips": [m, n - m],
                "reason": f"floor: too few real samples to split ({int(hr.sum())} in {n} clips)"}
    floors = [jsd(x, y, base) for x, y in zip(a[usable], rest[usable])]
    r = real.samples.get(name, np.zeros(0))
    order = np.argsort(r, kind="stable")
    masks = pick[usable]
    w1s = np.concatenate([_w1_split(r[order], masks[i:i + 16, rclip[order]]) for i in range(0, len(masks), 16)])
    return {"jsd_floor": float(np.median(floors)), "jsd_floor_interval": _quantiles(floors, q),
            "w1_floor": float(np.median(w1s)), "w1_floor_interval": _quantiles(w1s, q), "floor_clips": [m, n - m]}


def _floor_picks(clip_groups, n: int, k: int, splits: int, rng) -> np.ndarray:
    """[splits, n] bool, the picked side of each split: ``k`` clips, or whole groups while they fit in
    ``k`` clips (at least one group) when some clips share a group."""
    pick = np.zeros((splits, n), bool)
    group = sizes = None
    if clip_groups is not None:
        _, group, sizes = np.unique(clip_groups.astype(str), return_inverse=True, return_counts=True)
    for b in range(splits):
        if sizes is None or len(sizes) == n:  # every clip its own group
            pick[b, rng.choice(n, k, replace=False)] = True
        else:
            order = rng.permutation(len(sizes))
            fits = order[np.cumsum(sizes[order]) <= k]
            pick[b] = np.isin(group, fits if len(fits) else order[:1])
    return pick


def _bootstrap_jsd(real, gen, name, spec, base, reps, q, rng) -> list[float]:
    """Interval of JSD(real, generated) when the clips of both sets are resampled with replacement."""
    hr, _ = _clip_histograms(real, name, spec)
    hg, _ = _clip_histograms(gen, name, spec)
    wr = rng.multinomial(len(real.clips), np.full(len(real.clips), 1 / len(real.clips)), size=reps)
    wg = rng.multinomial(len(gen.clips), np.full(len(gen.clips), 1 / len(gen.clips)), size=reps)
    values = [jsd(x, y, base) for x, y in zip(wr @ hr, wg @ hg) if x.sum() > 0 and y.sum() > 0]
    return _quantiles(values, q) if values else None


def compare(real: SceneStats, gen: SceneStats, config: dict) -> dict:
    """Every feature's numbers, means over the nine (absent ones at their worst), and the extras."""
    rng = np.random.default_rng(int(config.get("seed", 0)))
    features = {name: compare_feature(real, gen, name, config, rng) for name in FEATURES}
    extra = {name: compare_feature(real, gen, name, config, rng) for name in EXTRA_FEATURES}
    scored = [f for f in features.values() if f["jsd"] is not None]
    floored = [f for f in scored if f["jsd_floor"] is not None]
    return {
        "features": features,
        "extra_features": extra,
        "mean_jsd": float(np.mean([f["jsd"] for f in scored])) if scored else None,
        "mean_jsd_floor": float(np.mean([f["jsd_floor"] for f in floored])) if floored else None,
        "features_scored": len(scored),
        "features_above_floor": sum(bool(f["above_floor"]) for f in scored),
        "jsd_base": float(config.get("jsd_base", 2)),
        "config_hash": config_hash(config),
        "feature_version": FEATURE_VERSION,
    }


def binned_pdfs(stats: SceneStats, config: dict) -> dict[str, dict]:
    """Per feature: bin edges and the probability density on them (zeros when empty)."""
    out = {}
    for name in (*FEATURES, *EXTRA_FEATURES):
        spec = config["features"][name]
        edges = bin_edges(spec)
        counts = histogram(stats.samples.get(name, np.zeros(0)), spec)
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
        if f["reason"]:
            verdict = f["reason"] if f["jsd"] is None else f"{verdict} ({f['reason']})"
        lines.append(
            f"| {name} | {f['n_real']} | {f['n_generated']} | {fmt(f['jsd'], f['jsd_interval'])} | "
            f"{fmt(f['jsd_floor'], f['jsd_floor_interval'])} | {fmt(f['w1'])} {unit} | "
            f"{fmt(f['w1_floor'])} | {verdict} |"
        )
    return "\n".join(lines)
