"""The report: every paper figure as PNG + SVG, all inlined into one offline report.html with previews."""

import base64
import io
import re

import numpy as np
import pytest
from PIL import Image

from vgtraj.extract.synth import moving_box, render
from vgtraj.metrics.divergence import binned_pdfs, compare, load_config
from vgtraj.metrics.evaluate import preview_gif
from vgtraj.metrics.scene_stats import FEATURES, SceneStats
from vgtraj.report.html import write_report
from vgtraj.report.plots import FIGURES, eval_figures, sweep_figure


def fake_stats(rng, n_clips, shift, prefix):
    keys = np.array([f"{prefix}{i}" for i in range(n_clips)], dtype=object)
    samples, clips = {}, {}
    for f in FEATURES:
        if f == "ego_speed_red" and prefix == "g":  # one empty feature: its panel must still render
            samples[f], clips[f] = np.zeros(0), np.zeros(0, dtype=object)
            continue
        samples[f] = rng.gamma(2.0, 2.0, 40 * n_clips) + shift
        clips[f] = np.repeat(keys, 40)
    return SceneStats(samples, clips, keys)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    rng = np.random.default_rng(0)
    config = dict(load_config(), bootstrap=20)
    real, gen = fake_stats(rng, 8, 0.0, "r"), fake_stats(rng, 6, 1.0, "g")
    result = compare(real, gen, config)
    pdfs = {"real": binned_pdfs(real, config), "generated": binned_pdfs(gen, config)}
    figures = eval_figures(pdfs, config, result, out)
    clips = [render([moving_box("a", 12, 5.0, 3.0, -2.0)], num_frames=12, key=f"k{i}") for i in range(3)]
    previews = {"real": preview_gif(clips), "generated": preview_gif(clips[:1])}
    path = write_report(
        out / "report.html",
        title="test report",
        result=result,
        config=config,
        figures={k: v["png"] for k, v in figures.items()},
        previews=previews,
        extra={"Safety": {"real": {"collision_rate": 0.1}, "generated": {"collision_rate": 0.2}}},
    )
    return out, path.read_text(), figures


def test_every_paper_figure_is_written_with_its_panels(report):
    out, _, figures = report
    assert set(figures) == {"static", "dynamics", "lights"}
    for name, features in FIGURES.items():
        assert len(figures[name]["fig"].axes) == len(features)
        with Image.open(out / f"{name}.png") as img:
            assert img.width > 300 * len(features) and img.height > 200
        assert (out / f"{name}.svg").read_text().lstrip().startswith("<?xml")
    assert sorted(f for names in FIGURES.values() for f in names) == sorted(FEATURES)


def test_report_inlines_every_figure_and_the_previews(report):
    out, html, _ = report
    for name in FIGURES:
        match = re.search(
            rf"id='fig-{name}' alt='{name}' src='data:image/png;base64,([A-Za-z0-9+/=]+)'", html
        )
        assert match, name
        assert base64.b64decode(match.group(1)) == (out / f"{name}.png").read_bytes()
    gifs = re.findall(r"src='data:image/gif;base64,([A-Za-z0-9+/=]+)'", html)
    assert len(gifs) == 2
    with Image.open(io.BytesIO(base64.b64decode(gifs[0]))) as gif:
        assert gif.n_frames == 12 and gif.width == 3 * 3 * 54 + 2 * 2  # one row of three clips


def test_report_is_self_contained_and_lists_every_feature(report):
    _, html, _ = report
    assert not re.search(r"""(src|href)=['"]?(https?:)?//""", html)  # nothing fetched from the network
    table = html[html.index("<table id='metrics'>") : html.index("</table>")]
    assert all(f"<td>{name}</td>" in table for name in FEATURES)
    assert "no generated samples" in table  # the empty feature says why it has no number
    assert "<table id='safety'>" in html


def test_sweep_figure_plots_trials(tmp_path):
    rows = [
        {"raster_config": f"scale_{s}", "mean_jsd": 0.1 * s, "mean_jsd_floor": 0.05, "sizes_jsd": 0.2}
        for s in (3, 5, 4)
    ]
    paths = sweep_figure(rows, "raster_config", FEATURES, tmp_path / "sweep")
    assert paths["png"].stat().st_size > 0 and paths["svg"].exists()


def test_learning_curves_carry_the_standard_errors_of_the_structural_read(tmp_path):
    from vgtraj.report.plots import curve_with_errors, learning_curves

    steps = np.array([250.0, 500.0, 750.0])
    curves = {"eval/structure/agents_per_frame": (steps, np.array([0.2, 0.5, 0.9])),
              "eval/structure/agents_per_frame_se": (np.array([250.0, 750.0]), np.array([0.05, 0.1])),
              "eval/structure_real/agents_per_frame": (steps, np.full(3, 0.9)),
              "eval/structure_real/agents_per_frame_se": (steps, np.full(3, 0.11)),
              "eval/structure/lane_share": (steps, np.array([0.1, 0.2, 0.25])),
              "eval/permanence/long_track_share": (steps, np.array([0.1, 0.3, 0.5])),
              "eval/permanence_real/long_track_share": (steps, np.full(3, 0.94)),
              "eval/structure/agent_patch_color_std": (steps, np.array([26.0, 36.0, 48.0])),
              "eval/structure_real/agent_patch_color_std": (steps, np.zeros(3))}
    _, values, errors = curve_with_errors(curves, "eval/structure/agents_per_frame")
    np.testing.assert_array_equal(values, [0.2, 0.5, 0.9])
    assert errors[0] == 0.05 and np.isnan(errors[1]) and errors[2] == 0.1  # matched by step, not by position
    assert curve_with_errors(curves, "eval/structure/lane_share")[2] is None
    assert learning_curves(curves, FEATURES, tmp_path / "curves")["png"].stat().st_size > 0
