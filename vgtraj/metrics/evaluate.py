"""The eval pipeline: shards (or extracted tables) -> statistics -> divergences -> plots, report, W&B.

Real and generated clips go through the same extraction (``vgtraj.extract.extract_clip``), so the
comparison never depends on where a clip came from. A folder holding ``*.tracks.parquet`` (the output
of ``vgtraj extract``) is read directly instead of re-extracting (no previews then).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vgtraj.errors import VgtrajError
from vgtraj.metrics.divergence import binned_pdfs, compare, load_config, summary_table
from vgtraj.metrics.scene_stats import LONG_TRACK_FRAMES, SceneStats, StatsParams, compute_stats

log = logging.getLogger(__name__)


@dataclass
class Side:
    """One set of clips, reduced to what evaluation needs."""

    label: str
    stats: SceneStats
    sources: list[str]
    previews: list = field(default_factory=list)  # a few Clip objects for the GIF
    skipped: int = 0
    num_clips: int = 0
    structure_frames: list = field(default_factory=list)  # frames of the first clips, for structural_stats


def concat_columns(tables: list[dict]) -> dict[str, np.ndarray]:
    tables = [t for t in tables if t and len(next(iter(t.values()))) > 0]
    if not tables:
        return {}
    keys = [k for k in tables[0] if all(k in t for t in tables)]
    return {k: np.concatenate([np.asarray(t[k]) for t in tables]) for k in keys}


STRUCTURE_CLIPS = 64  # the structural read of 16 clips left agents per frame a standard error of ~0.2


def extract_clips(clips, label: str, num_previews: int = 8, progress: bool = True, kept: list | None = None,
                  groups: dict | None = None):
    """Run the extraction on every clip: (tracks, lights, frames per clip, preview clips, skipped).

    ``kept`` (a list) receives (frames, meta) of the first ``STRUCTURE_CLIPS`` usable clips; ``groups``
    (a dict) each usable clip's split group: its meta's ``split_group``, else its key as read."""
    from vgtraj.extract import extract_clip
    from vgtraj.shards import Clip

    tracks, lights, frames, previews, skipped = [], [], {}, [], 0
    for clip in tqdm(clips, desc=f"extract {label}", unit="clip", disable=not progress, leave=False):
        group = str((clip.meta or {}).get("split_group") or clip.key)  # before a repeated key is renamed
        if clip.key in frames:  # the same key in two shards: statistics group by clip, keep them apart
            n = sum(k.split("#")[0] == clip.key for k in frames)
            log.warning(
                "%s clip key %s appears more than once; counting it as %s#%d", label, clip.key, clip.key, n
            )
            clip = Clip(f"{clip.key}#{n}", clip.frames, clip.meta, clip.truth)
        try:
            result = extract_clip(clip)
        except VgtrajError as exc:
            skipped += 1
            log.warning("skipping %s clip %s: %s", label, clip.key, exc)
            continue
        tracks.append(result.tracks)
        lights.append(result.lights)
        frames[clip.key] = clip.num_frames
        if groups is not None:
            groups[clip.key] = group
        if kept is not None and len(kept) < STRUCTURE_CLIPS:
            kept.append((clip.frames, clip.meta))
        if len(previews) < num_previews:
            previews.append(clip)
    return concat_columns(tracks), concat_columns(lights), frames, previews, skipped


def load_side(specs, label: str, params: StatsParams, num_previews: int = 8, progress: bool = True) -> Side:
    """Shards (files, folders, globs) or an extracted-tables folder -> statistics."""
    from vgtraj.shards import expand_shards, iter_clips

    specs = [str(s) for s in ([specs] if isinstance(specs, (str, os.PathLike)) else specs)]
    if len(specs) == 1 and Path(specs[0]).is_dir() and any(Path(specs[0]).glob("*.tracks.parquet")):
        from vgtraj.extract import read_tables
        from vgtraj.extract.tables import read_frame_counts

        tracks, lights = read_tables(specs[0])
        stats = compute_stats(tracks, lights, read_frame_counts(specs[0]), params)
        return Side(label, stats, specs, num_clips=len(stats.clips))
    paths = expand_shards(specs)
    return side_from_clips(iter_clips(paths), label, params, paths, num_previews, progress)


def side_from_clips(
    clips, label: str, params: StatsParams, sources: list[str], num_previews: int = 8, progress: bool = True
) -> Side:
    """Extract every clip and reduce the tracks to statistics; at least one clip must be usable."""
    kept: list = []
    groups: dict = {}
    tracks, lights, frames, previews, skipped = extract_clips(clips, label, num_previews, progress, kept, groups)
    if not frames:
        raise VgtrajError(f"no {label} clip could be evaluated in {', '.join(sources)} ({skipped} skipped)")
    stats = compute_stats(tracks, lights, frames, params)
    stats.clip_groups = np.array([groups.get(k, k) for k in stats.clips], dtype=object)
    return Side(label, stats, list(sources), previews, skipped, len(frames), kept)


def side_structure(side: Side, reference: dict | None = None) -> dict | None:
    """``structural_stats`` of a side's first clips (cropped to their shortest), or None without frames."""
    from vgtraj.metrics.structure import structural_stats

    if not side.structure_frames:
        return None
    t = min(len(f) for f, _ in side.structure_frames)
    return structural_stats(np.stack([f[:t] for f, _ in side.structure_frames]), side.structure_frames[0][1],
                            reference=reference)


def generate_clips(ckpt: str, num: int, seconds: float | None, seed: int, out_dir: Path,
                   decode: str | None = None) -> list[str]:
    """Generate ``num`` clips from a checkpoint into ``out_dir`` with the training stage's generator
    (``decode``: the layered head's painting, None for the checkpoint's own)."""
    try:
        from vgtraj.training.generate import generate_shards
    except ModuleNotFoundError:
        raise VgtrajError(
            "--ckpt needs the training stage (vgtraj.training.generate), which is not "
            "installed in this checkout; pass --generated SHARDS instead"
        ) from None
    if not Path(ckpt).is_file():
        raise VgtrajError(f"{ckpt}: no such checkpoint (train one with `vgtraj train` or pass --generated)")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}."))
    try:  # a fresh folder, swapped in when complete: a rerun replaces the clips of the last run
        generate_shards(ckpt=ckpt, num=num, seconds=seconds or 15.0, out=str(tmp), seed=seed, decode=decode)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [str(out_dir)]


def pdf_rows(pdfs: dict[str, dict]) -> list[list]:
    """Long-format rows (feature, bin_lo, bin_hi, label, density) for a W&B Table (well under 10k rows)."""
    rows = []
    for label, per_feature in pdfs.items():
        for name, pdf in per_feature.items():
            for lo, hi, d in zip(pdf["edges"][:-1], pdf["edges"][1:], pdf["density"]):
                rows.append([name, float(lo), float(hi), label, float(d)])
    return rows


STRUCTURE_KEYS = ("agents_per_frame", "agents_per_frame_se", "agent_area_m2", "agent_patch_m2",
                  "agent_patch_color_std", "ego_present", "lane_share", "lane_share_se", "lights_per_frame",
                  "unknown_per_frame", "diversity", "variation_rank", "temporal_l1", "temporal_change")


RATIO_KEYS = ("agents_per_frame", "agent_area_m2", "agent_patch_m2", "ego_present", "lane_share", "lights_per_frame",
              "temporal_l1", "temporal_change", "variation_rank")


PERMANENCE_KEYS = ("born_away_rate", "died_away_rate", "long_track_share")


def structure_ratios(structure: dict) -> dict:
    """generated ÷ real for the ``RATIO_KEYS`` both sides have a level of (real nonzero)."""
    real, gen = structure.get("real") or {}, structure.get("generated") or {}
    return {k: gen[k] / real[k] for k in RATIO_KEYS if gen.get(k) is not None and real.get(k)}


def structure_rows(structure: dict) -> dict:
    """The report's structure table: each side's read, and generated ÷ real where both have a level."""
    rows = {side: values for side, values in structure.items() if values}
    ratio = structure_ratios(structure)
    if ratio:
        rows["generated ÷ real"] = ratio
    return rows


def eval_scalars(result: dict) -> dict:
    """The scalars one evaluation logs (metrics.csv columns): JSD/W1 per feature, means, structure."""
    scalars = {f"eval/{n}/{k}": f[k] for n, f in result["features"].items() for k in ("jsd", "w1")
               if f[k] is not None}
    for key in ("mean_jsd", "mean_jsd_floor", "features_above_floor"):
        if result.get(key) is not None:
            scalars[f"eval/{key}"] = float(result[key])
    for group, keys in (("structure", STRUCTURE_KEYS), ("permanence", PERMANENCE_KEYS)):
        for side, suffix in (("generated", ""), ("real", "_real")):
            values = (result.get(group) or {}).get(side) or {}
            scalars.update({f"eval/{group}{suffix}/{k}": float(values[k]) for k in keys if values.get(k) is not None})
    return scalars


def wandb_payload(result: dict, pdfs: dict, figures: dict, prefix: str = "eval") -> dict:
    """What one evaluation logs: scalars per feature, the figures as images, binned PDFs as a table."""
    import wandb

    payload = {f"{prefix}/mean_jsd": result["mean_jsd"], f"{prefix}/mean_jsd_floor": result["mean_jsd_floor"]}
    for name, f in result["features"].items():
        for key in ("jsd", "jsd_floor", "w1", "w1_floor", "ks", "likelihood"):
            if f[key] is not None:
                payload[f"{prefix}/{name}/{key}"] = f[key]
    for side, values in result.get("safety", {}).items():
        for key, v in values.items():
            if isinstance(v, (int, float)) and v is not None:
                payload[f"{prefix}/safety/{side}/{key}"] = v
    for fig_name, fig in figures.items():
        payload[f"{prefix}/figures/{fig_name}"] = wandb.Image(fig["fig"])
    payload[f"{prefix}/pdfs"] = wandb.Table(
        columns=["feature", "bin_lo", "bin_hi", "set", "density"], data=pdf_rows(pdfs)
    )
    return {k: v for k, v in payload.items() if v is not None}


def score(real: Side, gen: Side, config: dict, real_structure: dict | None = None) -> tuple[dict, dict]:
    """Divergences, safety, permanence and structure of both sides; also returns the binned PDFs.

    ``real_structure``: the real side's ``side_structure`` when already known (the training callback)."""
    result = compare(real.stats, gen.stats, config)
    result["safety"] = {"real": real.stats.safety, "generated": gen.stats.safety}
    result["permanence"] = {"real": real.stats.permanence, "generated": gen.stats.permanence}
    result["counts"] = {
        "real_clips": real.num_clips,
        "generated_clips": gen.num_clips,
        "real_frames": real.stats.num_frames,
        "generated_frames": gen.stats.num_frames,
        "real_skipped": real.skipped,
        "generated_skipped": gen.skipped,
    }
    real_structure = real_structure or side_structure(real)
    result["structure"] = {"real": real_structure, "generated": side_structure(gen, real_structure)}
    pdfs = {"real": binned_pdfs(real.stats, config), "generated": binned_pdfs(gen.stats, config)}
    return result, pdfs


def evaluate(
    real,
    out: str | Path,
    generated=None,
    ckpt: str | None = None,
    num: int = 16,
    seconds: float | None = None,
    seed: int = 0,
    decode: str | None = None,
    config_path: str | None = None,
    wandb_mode: str | None = None,
    progress: bool = True,
    title: str | None = None,
    wandb_group: str | None = None,
    wandb_run=None,
    compare_to: str | None = None,
    allow_mismatch: bool = False,
) -> dict:
    """Compare generated clips (shards, or ``num`` clips generated from ``ckpt``) with the real ones.

    Writes ``metrics.json``, ``summary.md``, ``static|dynamics|lights.{png,svg}`` and ``report.html``
    under ``out`` and logs to W&B (``wandb_run`` if given, else a run of its own; mode from
    ``wandb_mode``, else $WANDB_MODE, default offline). ``compare_to``: another run's metrics.json,
    reported as differences; refused when its evaluation config hash or feature version differs,
    unless ``allow_mismatch``. ``decode``: with ``ckpt``, the layered head's painting of the samples
    (None: the checkpoint's own). Returns the metrics object.
    """
    from vgtraj.fileio import atomic_write
    from vgtraj.report.html import write_report
    from vgtraj.report.plots import eval_figures

    if (generated is None) == (ckpt is None):
        raise VgtrajError("give exactly one of --generated SHARDS or --ckpt CKPT")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(config_path)
    params = StatsParams.from_config(config)
    baseline = _load_baseline(compare_to, config, allow_mismatch) if compare_to else None
    real_side = load_side(real, "real", params, progress=progress)
    if ckpt is not None:
        generated = generate_clips(ckpt, num, seconds, seed, out / "generated", decode)
    gen_side = load_side(generated, "generated", params, progress=progress)

    result, pdfs = score(real_side, gen_side, config)
    result["ladder"] = realism_ladder(real, real_side, gen_side, config, params, seed, progress)
    if baseline is not None:
        result["compared_to"] = _against(result, baseline, compare_to)
    result["inputs"] = {
        "real": real_side.sources,
        "generated": gen_side.sources,
        "ckpt": ckpt,
        "decode": decode,
        "config": str(config_path or "conf/eval/default.yaml"),
    }
    figures = eval_figures(pdfs, config, result, out)
    previews = {
        label: preview_gif(side.previews) for label, side in (("real", real_side), ("generated", gen_side))
    }
    for label, gif in previews.items():
        if gif:
            atomic_write(out / f"preview_{label}.gif", gif)
    atomic_write(out / "summary.md", "\n\n".join((summary_table(result, config), ladder_table(result),
                                                   structure_table(result), tracks_table(result))) + "\n")
    result["wandb"] = _log_run(result, pdfs, figures, out, wandb_mode, wandb_group, wandb_run)
    atomic_write(out / "metrics.json", json.dumps(result, indent=1, default=str))
    extra = {"Safety": result["safety"], "Object permanence": result["permanence"]}
    if any(result["structure"].values()):
        extra = {"Structure (first clips of each side; diversity relative to real; _se: standard error over clips)":
                 structure_rows(result["structure"]), **extra}
    write_report(
        out / "report.html",
        title=title or f"vgtraj eval: {', '.join(gen_side.sources)[:120]}",
        result=result,
        config=config,
        figures={k: v["png"] for k, v in figures.items()},
        previews=previews,
        extra=extra,
    )
    import matplotlib.pyplot as plt

    for fig in figures.values():
        plt.close(fig["fig"])
    return result


LADDER = ("real (held out)", "frozen", "shuffled")


def frozen_clip(clip):
    """No motion: every frame is the clip's first frame."""
    from vgtraj.shards import Clip

    return Clip(clip.key, np.repeat(clip.frames[:1], clip.num_frames, 0), clip.meta)


def shuffled_clip(clip, rng: np.random.Generator):
    """No dynamics: the clip's frames in a random order (every frame stays a real frame)."""
    from vgtraj.shards import Clip

    return Clip(clip.key, clip.frames[rng.permutation(clip.num_frames)], clip.meta)


def realism_ladder(real_specs, real: Side, gen: Side, config: dict, params: StatsParams, seed: int = 0,
                   progress: bool = False) -> dict:
    """The same comparison for trivial baselines, so each generated number sits between them.

    ``k`` = as many real clips as generated ones (at most half) are held out; the other real clips are
    the reference for every rung: the held-out clips as they are ("as good as more real data"), frozen
    at their first frame (no motion) and shuffled in time (no dynamics). Needs the real clips' frames,
    so it is only built from shards (not from an extracted-tables folder).
    """
    from itertools import islice

    from vgtraj.shards import expand_shards, iter_clips

    specs = [str(s) for s in ([real_specs] if isinstance(real_specs, (str, os.PathLike)) else real_specs)]
    if len(specs) == 1 and Path(specs[0]).is_dir() and any(Path(specs[0]).glob("*.tracks.parquet")):
        return {"reason": "the real side is an extracted-tables folder: no frames for the baselines"}
    keys = np.array(sorted(real.stats.clips), dtype=object)
    k = min(gen.num_clips, len(keys) // 2)
    if k < 1:
        return {"reason": f"the ladder needs >= 2 real clips, found {len(keys)}"}
    rng = np.random.default_rng(seed)
    held = set(rng.choice(keys, k, replace=False).tolist())
    reference = real.stats.subset(np.array([c for c in keys if c not in held], dtype=object))
    clips = [c for c in islice(iter_clips(expand_shards(specs)), len(keys)) if c.key in held]
    quick = dict(config, bootstrap=0, floor_splits=0)
    rungs = {"real (held out)": real.stats.subset(np.array(sorted(held), dtype=object))}
    for name, make in (("frozen", frozen_clip), ("shuffled", lambda c: shuffled_clip(c, rng))):
        side = side_from_clips((make(c) for c in clips), name, params, ["ladder"], 0, progress)
        rungs[name] = side.stats
    out = {"held_out_clips": k, "reference_clips": len(keys) - k, "rungs": {}}
    for name, stats in rungs.items():
        res = compare(reference, stats, quick)
        out["rungs"][name] = {"mean_jsd": res["mean_jsd"],
                              "features": {f: v["jsd"] for f, v in res["features"].items()}}
    res = compare(reference, gen.stats, quick)
    out["rungs"]["generated"] = {"mean_jsd": res["mean_jsd"], "features": {f: v["jsd"] for f, v in res["features"].items()}}
    return out


def _load_baseline(path, config: dict, allow_mismatch: bool) -> dict:
    """Another run's metrics.json, checked for the same evaluation config hash and feature version."""
    from vgtraj.errors import InputError
    from vgtraj.metrics.divergence import config_hash
    from vgtraj.metrics.scene_stats import FEATURE_VERSION

    try:
        other = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(path, f"cannot read the metrics to compare with: {exc}") from None
    if not isinstance(other, dict) or "features" not in other:
        raise InputError(path, "not a vgtraj eval metrics.json (no 'features')")
    mine = (config_hash(config), FEATURE_VERSION)
    theirs = (other.get("config_hash"), other.get("feature_version"))
    if mine != theirs and not allow_mismatch:
        raise InputError(path, f"evaluated with config hash {theirs[0]} / feature version {theirs[1]}, this run "
                               f"uses {mine[0]} / {mine[1]}: the numbers are not comparable "
                               "(pass --allow-config-mismatch to compare anyway)")
    return other


def _against(result: dict, other: dict, path) -> dict:
    def delta(a, b):
        return None if a is None or b is None else a - b

    return {
        "path": str(path),
        "config_matches": other.get("config_hash") == result["config_hash"]
        and other.get("feature_version") == result["feature_version"],
        "mean_jsd_delta": delta(result["mean_jsd"], other.get("mean_jsd")),
        "jsd_delta": {n: delta(f["jsd"], (other["features"].get(n) or {}).get("jsd"))
                      for n, f in result["features"].items()},
    }


def preview_gif(clips, max_frames: int = 100) -> bytes:
    """The first ``max_frames`` of a few clips side by side, as `vgtraj preview` draws them (GIF bytes)."""
    if not clips:
        return b""
    from vgtraj.raster.preview import write_preview
    from vgtraj.shards import Clip

    short = [Clip(c.key, c.frames[:max_frames], c.meta) for c in clips]
    with tempfile.TemporaryDirectory() as tmp:
        return write_preview(short, Path(tmp) / "preview.gif", scale=3, columns=len(short)).read_bytes()


def _log_run(result, pdfs, figures, out: Path, mode, group, run) -> dict:
    mode = mode or os.environ.get("WANDB_MODE", "offline")
    if mode == "disabled" and run is None:
        return {"mode": "disabled"}
    import wandb

    own = run is None
    if own:
        try:
            run = wandb.init(
                project=os.environ.get("WANDB_PROJECT", "vgtraj"),
                job_type="eval",
                mode=mode,
                dir=str(out),
                group=group,
                config={"inputs": result["inputs"]},
                reinit="finish_previous",
            )
        except (wandb.errors.Error, ValueError, OSError) as exc:  # e.g. online without credentials
            log.warning("W&B logging skipped (%s); use --wandb offline and `wandb sync` later", exc)
            return {"mode": mode, "error": str(exc)}
    run.log({**wandb_payload(result, pdfs, figures), **eval_scalars(result)})
    run.summary.update({"mean_jsd": result["mean_jsd"], "mean_jsd_floor": result["mean_jsd_floor"]})
    info = {"mode": mode, "run_id": run.id, "dir": str(getattr(run, "dir", out))}
    if own:
        run.finish()
    return info


def print_summary(result: dict, config_path: str | None = None) -> None:
    print(summary_table(result, load_config(config_path)))
    print()
    print(ladder_table(result))
    print()
    print(structure_table(result))
    print()
    print(tracks_table(result))
    if result.get("compared_to"):
        c = result["compared_to"]
        print(f"\nmean JSD {result['mean_jsd']:.3f}, {c['mean_jsd_delta']:+.3f} against {c['path']}"
              + ("" if c["config_matches"] else " (different evaluation config: not comparable)"))


STRUCTURE_SUMMARY = ("agents_per_frame", "agent_area_m2", "ego_present", "lane_share", "temporal_l1",
                     "variation_rank")


def structure_table(result: dict) -> str:
    """Markdown: the structural read of both sides (± a standard error over clips) and their ratio."""
    structure = result.get("structure") or {}
    real, gen = structure.get("real"), structure.get("generated")
    if not real or not gen:
        return "Structure: not read (no frames kept)"

    def cell(values: dict, key: str) -> str:
        if values.get(key) is None:
            return "–"
        se = values.get(f"{key}_se")
        return f"{values[key]:.3g}" + (f" ± {se:.2g}" if se is not None else "")

    ratios = structure_ratios(structure)
    lines = [f"Structure ({real['clips']} real and {gen['clips']} generated clips; ± one standard error over clips):",
             "", "| measure | real | generated | generated ÷ real |", "|---|---:|---:|---:|"]
    for key in STRUCTURE_SUMMARY:
        ratio = f"{ratios[key]:.2f}" if key in ratios else "–"
        lines.append(f"| {key} | {cell(real, key)} | {cell(gen, key)} | {ratio} |")
    return "\n".join(lines)


def tracks_table(result: dict) -> str:
    """Markdown: whether the tracked objects behave as objects. A real road user enters and leaves at the
    frame's border; a blob the detector sees in some frames and not in others is born and dies in
    mid-frame, so a generator can match the per-frame counts with flicker and still fail here."""
    permanence, safety, counts = (result.get(k) or {} for k in ("permanence", "safety", "counts"))
    sides = [s for s in ("real", "generated") if (permanence.get(s) or {}).get("tracks")]
    if not sides:
        return "Tracks: none on either side"

    def percent(value) -> str:
        return "–" if value is None else f"{100 * value:.1f} %"

    rows = {"tracks per clip": {s: f"{permanence[s]['tracks'] / (counts.get(f'{s}_clips') or 1):.1f}" for s in sides},
            "born away from the border": {s: percent(permanence[s]["born_away_rate"]) for s in sides},
            "died away from the border": {s: percent(permanence[s]["died_away_rate"]) for s in sides},
            f"detections in tracks of {LONG_TRACK_FRAMES}+ frames": {
                s: percent(permanence[s].get("long_track_share")) for s in sides},
            "frames with a collision": {s: percent((safety.get(s) or {}).get("collision_rate")) for s in sides}}
    lines = ["Tracks (agents and lights; a real road user is there from the first frame or enters at the frame's "
             "border, and leaves at the border or stays to the last frame):", "",
             "| measure | real | generated |", "|---|---:|---:|"]
    lines += [f"| {name} | {row.get('real', '–')} | {row.get('generated', '–')} |" for name, row in rows.items()]
    return "\n".join(lines)


def ladder_table(result: dict) -> str:
    """Markdown: mean JSD and per-feature JSD of each rung against the same held-out reference."""
    ladder = result.get("ladder") or {}
    if "rungs" not in ladder:
        return f"Realism ladder: {ladder.get('reason', 'not computed')}"
    names = list(next(iter(ladder["rungs"].values()))["features"])
    lines = [f"Realism ladder ({ladder['held_out_clips']} clips per rung against {ladder['reference_clips']} "
             "other real clips; JSD, lower is better):", "",
             "| rung | mean JSD | " + " | ".join(names) + " |", "|---|---:|" + "---:|" * len(names)]
    for rung, r in ladder["rungs"].items():
        cells = ["–" if r["features"][n] is None else f"{r['features'][n]:.3f}" for n in names]
        mean = "–" if r["mean_jsd"] is None else f"{r['mean_jsd']:.3f}"
        lines.append(f"| {rung} | {mean} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def synthetic_tables(num_clips: int, frames: int, agents: int, seed: int = 0) -> tuple[dict, dict]:
    """Random tracks/lights tables of a given size, for `vgtraj bench eval` (not for statistics)."""
    rng = np.random.default_rng(seed)
    n = num_clips * frames * (agents + 1)
    clip = np.repeat([f"c{i:05d}" for i in range(num_clips)], frames * (agents + 1)).astype(object)
    frame = np.tile(np.repeat(np.arange(frames), agents + 1), num_clips)
    tid = np.tile(np.arange(agents + 1), num_clips * frames)
    cat = np.where(tid == 0, "ego", np.where(tid == agents, "light", "agent")).astype(object)
    tracks = {
        "clip": clip,
        "frame": frame,
        "track_id": tid,
        "category": cat,
        "x": rng.uniform(-9, 9, n),
        "y": rng.uniform(-5, 5, n),
        "heading": rng.uniform(-1.5, 1.5, n),
        "length": rng.uniform(3, 5, n),
        "width": rng.uniform(1.6, 2.1, n),
        "area": rng.uniform(3, 14, n),
        "touches_border": rng.random(n) < 0.3,
        "rel_speed": rng.gamma(2, 2, n),
        "rel_accel": rng.normal(0, 1, n),
        "rel_vx": rng.normal(0, 4, n),
        "rel_ax": rng.normal(0, 1, n),
    }
    light = cat == "light"
    lights = {k: tracks[k][light] for k in ("clip", "frame", "track_id", "x", "y")}
    lights.update(state=rng.choice([1, 3], light.sum()), ego_speed=rng.uniform(0, 12, light.sum()))
    return tracks, lights


def bench_eval(num_clips: int = 120, frames: int = 150, agents: int = 3, runs: int = 5) -> dict:
    """Median seconds of the statistics and of the divergences (floors included) on synthetic tables."""
    import time

    config = load_config()
    real_t, real_l = synthetic_tables(num_clips, frames, agents, seed=0)
    gen_t, gen_l = synthetic_tables(max(2, num_clips * 2 // 3), frames, agents, seed=1)
    stats_s, compare_s = [], []
    for _ in range(runs):
        start = time.perf_counter()
        real = compute_stats(real_t, real_l)
        gen = compute_stats(gen_t, gen_l)
        stats_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        compare(real, gen, config)
        compare_s.append(time.perf_counter() - start)
    rows = len(real_t["clip"]) + len(gen_t["clip"])
    return {
        "stats_s": float(np.median(stats_s)),
        "compare_s": float(np.median(compare_s)),
        "rows": rows,
        "rows_per_s": rows / float(np.median(stats_s)),
        "real_clips": num_clips,
        "frames": frames,
        "agents_per_frame": agents,
        "bootstrap": int(config.get("bootstrap", 200)),
        "runs": runs,
    }
