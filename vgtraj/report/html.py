"""A self-contained report.html: figures, GIF previews and tables inlined, so it opens offline anywhere."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from vgtraj.fileio import atomic_write

STYLE = """
body{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}
h1{font-size:22px}h2{font-size:18px;margin-top:28px;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td:first-child,#metrics td:last-child{text-align:left}.above{background:#fde2e2}.within{background:#e2f5e2}
img{max-width:100%}.previews{display:flex;gap:32px;flex-wrap:wrap}.previews figure{margin:0}
.pixel{image-rendering:pixelated}.note{color:#666;font-size:12px}
"""


def data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


def _fmt(v, digits=3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return html.escape(str(v))


def _interval(v, iv) -> str:
    return _fmt(v) + (f" <span class='note'>[{iv[0]:.3f}, {iv[1]:.3f}]</span>" if iv else "")


def metrics_table(result: dict, config: dict) -> str:
    head = (
        "<tr><th>feature</th><th>n real</th><th>n generated</th><th>JSD [interval]</th>"
        "<th>JSD floor [interval]</th><th>W1</th><th>W1 floor</th><th>KS</th><th>likelihood</th>"
        "<th>vs floor</th></tr>"
    )
    rows = []
    for name, f in result["features"].items():
        unit = html.escape(config["features"][name].get("unit", ""))
        if f["jsd"] is None:
            verdict, cls = html.escape(f.get("reason") or "no samples"), ""
        elif f["above_floor"] is None:
            verdict, cls = "no floor", ""
        else:
            verdict, cls = ("above floor", "above") if f["above_floor"] else ("within floor", "within")
            if f.get("reason"):
                verdict += f" ({html.escape(f['reason'])})"
        rows.append(
            f"<tr class='{cls}'><td>{html.escape(name)}</td><td>{f['n_real']}</td><td>{f['n_generated']}</td>"
            f"<td>{_interval(f['jsd'], f['jsd_interval'])}</td>"
            f"<td>{_interval(f['jsd_floor'], f['jsd_floor_interval'])}</td>"
            f"<td>{_fmt(f['w1'])} {unit}</td><td>{_fmt(f['w1_floor'])} {unit}</td>"
            f"<td>{_fmt(f['ks'])}</td><td>{_fmt(f.get('likelihood'))}</td>"
            f"<td>{verdict}</td></tr>"
        )
    return f"<table id='metrics'>{head}{''.join(rows)}</table>"


def ladder_html(result: dict) -> str:
    """The realism ladder: each rung's JSD against the same held-out real reference."""
    ladder = result.get("ladder") or {}
    if "rungs" not in ladder:
        return f"<h2>Realism ladder</h2><p class='note'>{html.escape(ladder.get('reason', 'not computed'))}</p>"
    names = list(next(iter(ladder["rungs"].values()))["features"])
    head = "<tr><th>rung</th><th>mean JSD</th>" + "".join(f"<th>{html.escape(n)}</th>" for n in names) + "</tr>"
    body = "".join(
        f"<tr><td>{html.escape(rung)}</td><td>{_fmt(r['mean_jsd'])}</td>"
        + "".join(f"<td>{_fmt(r['features'][n])}</td>" for n in names) + "</tr>"
        for rung, r in ladder["rungs"].items())
    return (f"<h2>Realism ladder</h2><p class='note'>{ladder['held_out_clips']} real clips held out and, from the "
            "same clips, frozen at their first frame (no motion) and shuffled in time (no dynamics), each "
            f"compared with the other {ladder['reference_clips']} real clips, like the generated clips: a "
            "generated number belongs between the held-out row and the trivial ones.</p>"
            f"<table id='ladder'>{head}{body}</table>")


def dict_table(rows: dict[str, dict], table_id: str) -> str:
    """Keys as rows, the union of the inner keys as columns (e.g. real / generated safety)."""
    cols = sorted({k for d in rows.values() for k in d})
    head = "<tr><th></th>" + "".join(f"<th>{html.escape(c)}</th>" for c in cols) + "</tr>"
    body = "".join(
        "<tr><td>"
        + html.escape(name)
        + "</td>"
        + "".join(f"<td>{_fmt(d.get(c))}</td>" for c in cols)
        + "</tr>"
        for name, d in rows.items()
    )
    return f"<table id='{table_id}'>{head}{body}</table>"


def write_report(
    path: Path,
    *,
    title: str,
    result: dict,
    config: dict,
    figures: dict[str, Path],
    previews: dict[str, bytes],
    extra: dict | None = None,
) -> Path:
    """Write report.html atomically. ``figures``: name -> PNG path; ``previews``: label -> GIF bytes."""
    path = Path(path)
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
        f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>",
    ]
    mean, floor = result.get("mean_jsd"), result.get("mean_jsd_floor")
    parts.append(
        f"<p>Mean JSD over features: <b>{_fmt(mean)}</b> (real-vs-real floor {_fmt(floor)}); "
        f"{result.get('features_above_floor', 0)} of {len(result['features'])} features above their floor. "
        f"JSD base {result.get('jsd_base', 2):g} on fixed bins; a feature with samples on one side only counts "
        "as the worst (JSD 1, above floor); W1 on raw samples; floor = median JSD between as many real clips "
        "as there are generated ones and the other real clips (its interval: quantiles over random splits; "
        "'above' = beyond the upper one); JSD intervals are bootstrap quantiles (clips resampled with "
        "replacement); likelihood (WOSAC-style, higher is better) = exp(mean log-probability of the real "
        "values under the generated histogram). Evaluation config hash "
        f"{html.escape(str(result.get('config_hash')))}, feature version {result.get('feature_version')}.</p>"
    )
    parts.append("<h2>Divergences</h2>" + metrics_table(result, config))
    parts.append(ladder_html(result))
    for fig_name, png in figures.items():
        uri = data_uri(Path(png).read_bytes(), "image/png")
        parts.append(
            f"<h2>{html.escape(fig_name)}</h2><img id='fig-{html.escape(fig_name)}' "
            f"alt='{html.escape(fig_name)}' src='{uri}'>"
        )
    if previews:
        parts.append("<h2>Previews</h2><div class='previews'>")
        for label, gif in previews.items():
            if gif:
                parts.append(
                    f"<figure><figcaption>{html.escape(label)}</figcaption>"
                    f"<img class='pixel' id='preview-{html.escape(label)}' src='{data_uri(gif, 'image/gif')}'>"
                    "</figure>"
                )
        parts.append("</div>")
    for name, rows in (extra or {}).items():
        parts.append(f"<h2>{html.escape(name)}</h2>" + dict_table(rows, name.lower().replace(" ", "-")))
    parts.append(
        "<h2>Raw metrics</h2><details><summary>metrics.json</summary><pre>"
        + html.escape(json.dumps(result, indent=1))
        + "</pre></details></body></html>"
    )
    atomic_write(path, "".join(parts))
    return path



def write_training_report(run_dir, out: Path | None = None) -> Path:
    """``RUN_DIR/report.html``: the run's evaluation scalars against the iteration (from metrics.csv),
    the latest evaluation's paper figures (``RUN_DIR/eval/iter-*``) and the last values as a table."""
    from vgtraj.errors import InputError
    from vgtraj.metrics.scene_stats import FEATURES
    from vgtraj.report.plots import dynamics_curves, learning_curves, read_curves

    run_dir = Path(run_dir)
    csv_path = run_dir / "metrics.csv"
    if not csv_path.is_file():
        raise InputError(run_dir, "no metrics.csv: not a `vgtraj train` run folder (trainer.default_root_dir)")
    curves = read_curves(csv_path)
    if not curves:
        raise InputError(csv_path, "no eval/* columns: the run has no SceneStatsEval evaluation yet "
                                   "(enable it in the preset, see the README)")
    out = Path(out or run_dir / "report.html")
    paths = learning_curves(curves, FEATURES, out.parent / "learning_curves")
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>vgtraj run {html.escape(run_dir.name)}</title>",
        f"<style>{STYLE}</style></head><body><h1>Training run {html.escape(str(run_dir))}</h1>",
        "<p>Scene statistics of G_ema samples (SceneStatsEval) against the iteration. Divergences: lower is "
        "better, a feature the samples never show counts as JSD 1. Structure: the samples' agents per frame, "
        "ego presence, lane-grey share and diversity (mean pairwise frame distance relative to the real "
        "clips'; collapse reads as 0) and variation rank (along how many directions the samples differ: one "
        "layout moved about reads near 1); dashed lines are the real clips' values, bars and the bands about "
        "them one standard error over clips.</p>",
        f"<h2>Learning curves</h2><img id='learning-curves' src='{data_uri(paths['png'].read_bytes(), 'image/png')}'>",
    ]
    moves = read_curves(csv_path, prefix="dynamics/")
    if moves:
        figure = dynamics_curves(moves, out.parent / "g_dynamics")
        parts += ["<h2>How G moves</h2><p>A G that learns drifts about as far as its steps add up to; one that "
                  "oscillates drifts far less. Each block's say: the gradient of a fixed random read-out of G's "
                  "clips with respect to the block's weights, relative to them.</p>",
                  f"<img id='g-dynamics' src='{data_uri(figure['png'].read_bytes(), 'image/png')}'>"]
    last = {k: (int(v[0][-1]), float(v[1][-1])) for k, v in sorted(curves.items()) if len(v[0])}
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{step}</td><td>{_fmt(val)}</td></tr>"
                   for k, (step, val) in last.items())
    parts.append(f"<h2>Last values</h2><table id='last'><tr><th>scalar</th><th>iteration</th><th>value</th></tr>"
                 f"{rows}</table>")
    evals = sorted((run_dir / "eval").glob("iter-*")) if (run_dir / "eval").is_dir() else []
    if evals:
        parts.append(f"<h2>Latest evaluation ({html.escape(evals[-1].name)})</h2>")
        for png in sorted(evals[-1].glob("*.png")):
            parts.append(f"<img alt='{html.escape(png.stem)}' src='{data_uri(png.read_bytes(), 'image/png')}'>")
    parts.append("</body></html>")
    atomic_write(out, "".join(parts))
    return out
