"""Real-vs-generated PDFs laid out like the paper's figures, and the sweep comparison plot (matplotlib Agg).

Three figures: ``static`` (sizes, min centre distance, density, unknowns), ``dynamics`` (relative speed,
relative acceleration, min edge distance) and ``lights`` (ego speed near green / red). Each panel shows
both PDFs on the fixed evaluation bins with the JSD and its real-vs-real floor in the title.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vgtraj.fileio import atomic_path  # noqa: E402

FIGURES = {
    "static": ("sizes", "min_center_distance", "density", "unknown_per_frame"),
    "dynamics": ("rel_speed", "rel_accel", "min_edge_distance"),
    "lights": ("ego_speed_green", "ego_speed_red"),
}
COLORS = {"real": "#1f77b4", "generated": "#d62728"}


def _title(name: str, spec: dict, feature: dict | None) -> str:
    title = spec.get("label", name)
    if feature is None:
        return title
    if feature.get("jsd") is None:
        side = "real" if not feature.get("n_real") else "generated"
        return f"{title}\nnot compared: no {side} samples"
    floor = feature.get("jsd_floor")
    floor_text = f", floor {floor:.3f}" if floor is not None else ""
    return f"{title}\nJSD {feature['jsd']:.3f}{floor_text}"


def pdf_figure(names, pdfs: dict[str, dict], config: dict, result: dict | None = None):
    """One row of panels; ``pdfs`` maps a label (real, generated) to binned_pdfs() output."""
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        spec = config["features"][name]
        for label, per_feature in pdfs.items():
            pdf = per_feature[name]
            if not pdf["n"]:
                continue
            ax.stairs(
                pdf["density"],
                pdf["edges"],
                label=f"{label} (n={pdf['n']})",
                color=COLORS.get(label),
                fill=label == "real",
                alpha=0.35 if label == "real" else 1.0,
                linewidth=1.6,
            )
        ax.set_xlabel(f"{spec.get('label', name)} ({spec.get('unit', '')})")
        ax.set_ylabel("PDF")
        ax.set_title(_title(name, spec, (result or {}).get("features", {}).get(name)), fontsize=9)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes, color="grey")
    fig.tight_layout()
    return fig


def save_figure(fig, stem: Path) -> dict[str, Path]:
    """Write ``stem.png`` and ``stem.svg``; the caller keeps or closes the figure."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = {}
    for ext in ("png", "svg"):
        path = stem.with_suffix(f".{ext}")
        with atomic_path(path, suffix=f".{ext}") as tmp:
            fig.savefig(tmp, dpi=110)
        paths[ext] = path
    return paths


def eval_figures(pdfs: dict[str, dict], config: dict, result: dict | None, out_dir: Path) -> dict[str, dict]:
    """All three paper figures as PNG + SVG under ``out_dir``; returns {figure: {png, svg, fig}}."""
    out = {}
    for fig_name, names in FIGURES.items():
        fig = pdf_figure(names, pdfs, config, result)
        out[fig_name] = {**save_figure(fig, out_dir / fig_name), "fig": fig}
    return out


def short_label(value) -> str:
    """A parameter value for a label: preset paths as their file stem, anything else as written."""
    text = str(value)
    return Path(text).stem if text.endswith((".yaml", ".yml")) else text


def sweep_figure(rows: list[dict], param: str, features, stem: Path) -> dict[str, Path]:
    """JSD per feature (and its floor) against the swept parameter, one line per feature."""
    rows = sorted(rows, key=lambda r: (str(type(r.get(param))), r.get(param)))
    xs = [short_label(r.get(param)) for r in rows]
    fig, ax = plt.subplots(figsize=(9, 4))
    for name in features:
        ys = [r.get(f"{name}_jsd") for r in rows]
        ys = [np.nan if y is None else y for y in ys]
        if not np.all(np.isnan(ys)):
            ax.plot(xs, ys, marker="o", label=name)
    means = [np.nan if r.get("mean_jsd") is None else r["mean_jsd"] for r in rows]
    ax.plot(xs, means, marker="s", color="black", linewidth=2.5, label="mean JSD")
    floors = [np.nan if r.get("mean_jsd_floor") is None else r["mean_jsd_floor"] for r in rows]
    ax.plot(xs, floors, linestyle="--", color="grey", label="mean floor")
    ax.set_xlabel(param)
    ax.set_ylabel("JSD (generated vs real)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    paths = save_figure(fig, stem)
    plt.close(fig)
    return paths


def read_curves(csv_path: Path, prefix: str = "eval/") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{column: (steps, values)} for every ``prefix`` column of a Lightning metrics.csv (blank cells skipped)."""
    import csv

    curves: dict[str, list] = {}
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                step = float(row.get("step") or "nan")
            except ValueError:
                continue
            for key, cell in row.items():
                if key and key.startswith(prefix) and cell not in (None, ""):
                    try:
                        curves.setdefault(key, []).append((step, float(cell)))
                    except ValueError:
                        continue
    out = {}
    for key, pts in curves.items():
        pts = sorted(p for p in pts if np.isfinite(p[0]))
        out[key] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return out


def curve_with_errors(curves: dict, key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(steps, values, standard errors) of ``key``, the errors read from ``key + "_se"`` at the same steps
    (NaN where a step has none; None without the column): a read of 16 clips is a draw, and the bars say
    how far the next draw may land."""
    steps, values = curves[key]
    if f"{key}_se" not in curves:
        return steps, values, None
    se = dict(zip(*curves[f"{key}_se"]))
    return steps, values, np.array([se.get(s, np.nan) for s in steps])


def learning_curves(curves: dict, features, stem: Path) -> dict[str, Path]:
    """Evaluation scalars against the iteration: mean JSD (+ floor, features above it), each feature's JSD,
    and the structural measures of the samples with the real clips' values as dashed lines; where the
    read has standard errors (agents per frame, lane share), error bars and a band about the real line.
    The last panel says whether agents become flat boxes: with the demo preset trained 3,000 iterations it
    rose from 26 to 48 while the patches' area reached a car's (docs/learning.md, session 26)."""
    fig, axes = plt.subplots(1, 5, figsize=(23, 3.8))
    ax = axes[0]
    for key, style in (("eval/mean_jsd", "-o"), ("eval/mean_jsd_floor", "--")):
        if key in curves:
            ax.plot(*curves[key], style, label=key.split("/")[-1], color="black" if style == "-o" else "grey")
    ax.set_ylim(0, 1)
    ax.set_title("mean JSD of the nine features (lower is better)", fontsize=9)
    if "eval/features_above_floor" in curves:
        twin = ax.twinx()
        twin.plot(*curves["eval/features_above_floor"], ":s", color="#d62728", label="features above floor")
        twin.set_ylim(0, len(features))
        twin.set_ylabel("features above floor", color="#d62728")
    ax = axes[1]
    for name in features:
        key = f"eval/{name}/jsd"
        if key in curves:
            ax.plot(*curves[key], marker=".", label=name)
    ax.set_ylim(0, 1)
    ax.set_title("JSD per feature", fontsize=9)
    panels = ((axes[2], ("structure/agents_per_frame", "structure/lights_per_frame", "structure/unknown_per_frame"),
               "objects per frame (dashed: real)"),
              (axes[3], ("structure/ego_present", "structure/lane_share", "structure/diversity",
                         "structure/temporal_change", "permanence/long_track_share"),
               "ego present, lanes, diversity, motion, detections in lasting tracks (dashed: real)"),
              # flat or soft: a real agent is one colour (spread 0), a soft blob of mixed colours is not
              (axes[4], ("structure/agent_patch_color_std",), "colour spread in agent patches, RGB std (real 0: flat)"))
    for ax, keys, title in panels:
        for i, key in enumerate(keys):
            color = f"C{i}"
            group, name = key.split("/")
            if f"eval/{key}" in curves:
                steps, values, errors = curve_with_errors(curves, f"eval/{key}")
                ax.errorbar(steps, values, yerr=errors, fmt="-o", color=color, capsize=2, label=name)
            real = curves.get(f"eval/{group}_real/{name}")
            if real is not None and len(real[1]):
                ax.axhline(real[1][-1], color=color, linestyle="--", linewidth=1)
                real_se = curves.get(f"eval/{group}_real/{name}_se")
                if real_se is not None and len(real_se[1]):
                    ax.axhspan(real[1][-1] - real_se[1][-1], real[1][-1] + real_se[1][-1], color=color, alpha=0.12)
            elif name == "diversity" and f"eval/{key}" in curves:
                ax.axhline(1.0, color=color, linestyle="--", linewidth=1)  # diversity is relative to real
        ax.set_title(title, fontsize=9)
    # cars or specks: a count alone cannot tell (the patches: car-sized but soft, before the colour split)
    _twin_curves(axes[2], curves, (("agent_area_m2", ":s", "#8c564b", "agent area"),
                                   ("agent_patch_m2", ":^", "#e377c2", "agent-coloured patch")), "median agent area (m²)")
    # one layout moved about, or many: L1 diversity cannot tell
    _twin_curves(axes[3], curves, (("variation_rank", ":D", "#7f7f7f", "variation rank"),), "variation rank")
    for ax in axes:
        ax.set_xlabel("iteration")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    paths = save_figure(fig, stem)
    plt.close(fig)
    return paths


def _twin_curves(ax, curves: dict, lines, ylabel: str) -> None:
    """Structural measures on their own scale, on a twin of ``ax``: (name, style, colour, label) each, the
    real clips' value of the first as a dashed line. Nothing is drawn without the first's curve."""
    first, _, color, _ = lines[0]
    if f"eval/structure/{first}" not in curves:
        return
    twin = ax.twinx()
    for name, style, line_color, label in lines:
        if f"eval/structure/{name}" in curves:
            twin.plot(*curves[f"eval/structure/{name}"], style, color=line_color, label=label)
    real = curves.get(f"eval/structure_real/{first}")
    if real is not None and len(real[1]):
        twin.axhline(real[1][-1], color=color, linestyle="--", linewidth=1)
    twin.legend(fontsize=7, loc="lower right")
    twin.set_ylim(bottom=0)
    twin.set_ylabel(ylabel, color=color)


def dynamics_curves(curves: dict, stem: Path) -> dict[str, Path]:
    """How G moves against the iteration (``dynamics/*`` of metrics.csv): its step and drift beside the
    spread of real clips; each block's say in its clips on a log scale (a block whose say falls by
    orders of magnitude no longer shapes the samples); and along how many directions each block's output
    still varies between samples (near 1: every sample carries the same few features)."""
    fig, axes = plt.subplots(1, 3, figsize=(18, 3.8))
    for key, style in (("dynamics/g_step_l1", "-"), ("dynamics/g_drift_l1", "-"), ("dynamics/real_spread_l1", "--")):
        if key in curves:
            axes[0].plot(*curves[key], style, label=key.split("/")[-1])
    axes[0].set_title("G's step and drift, pixels in [-1, 1] (dashed: two real clips apart)", fontsize=9)
    for ax, kind, title in ((axes[1], "say", "each block's say in G's clips"),
                            (axes[2], "rank", "directions of sample variation in each block's output")):
        keys = sorted(k for k in curves if k.startswith(f"dynamics/{kind}/"))
        temporal = [k for k in keys if k.split("/")[-1].startswith("t")]
        frame = [k for k in keys if k not in temporal]
        for group, cmap in ((temporal, plt.cm.Blues), (frame, plt.cm.Oranges)):
            for i, key in enumerate(group):
                ax.plot(*curves[key], color=cmap(0.4 + 0.6 * i / max(1, len(group) - 1)), label=key.split("/")[-1])
        if keys:
            ax.set_yscale("log")
        ax.set_title(f"{title} (t: temporal, coarsest first; f: per-frame)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("iteration")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths = save_figure(fig, stem)
    plt.close(fig)
    return paths
