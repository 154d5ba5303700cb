"""The HTML report: the figure converter (against the figure's own data), the PNG carrier,
the page's structure, and one job's page opened in headless Chromium.

The other jobs' pages are opened by the tests that already run those jobs
(:func:`tests.browser.check_report_page`), so no job runs twice for its page.
"""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from elevdesign.cli import main
from elevdesign.report.html import HtmlReportError, render_html_report, write_html_report
from elevdesign.report.interactive import (
    FIGURE_POINT_BUDGET,
    MAX_POINTS_PER_LINE,
    MIN_POINTS_PER_LINE,
    decode_array,
    embed_in_png,
    figure_to_plotly,
    read_from_png,
    thin_line,
)
from elevdesign.report.plotting import save_figure

from .browser import HOVER_AND_ZOOM_JS, check_report_page, table_row

PAPER = Path(__file__).resolve().parents[1] / "problems" / "paper.toml"


def _two_panel_figure():
    fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    t = np.linspace(0.0, 2.0, 201)
    a.plot(t, np.sin(3 * t), "o--", ms=3, mfc="none", color="C1", label="sine")
    a.axhline(0.5, color="r", lw=1.5, label="limit 0.5")
    a.set_ylabel("x [mm]")
    a.set_title("(a) panel")
    a.legend()
    b.semilogy(t, np.exp(3 * t), label="exp")
    b.axvline(1.0, color="k")
    b.set_xlabel("time [s]")
    b.set_ylabel("force [N]")
    b.text(0.5, 0.9, "note", transform=b.transAxes)
    fig.suptitle("two panels")
    fig.tight_layout()
    return fig, t


def test_a_figure_of_lines_converts_with_its_data_styles_axes_and_layout():
    fig, t = _two_panel_figure()
    spec = figure_to_plotly(fig)
    pos = [ax.get_position() for ax in fig.axes]
    plt.close(fig)
    assert spec is not None
    data, layout = spec["data"], spec["layout"]
    assert [d["name"] for d in data] == ["sine", "limit 0.5", "exp", ""]
    sine = data[0]
    np.testing.assert_allclose(decode_array(sine["x"]), t, rtol=1e-6)        # float32 on the page
    np.testing.assert_allclose(decode_array(sine["y"]), np.sin(3 * t), rtol=1e-6, atol=1e-7)
    assert sine["mode"] == "lines+markers" and sine["line"]["dash"] == "dash"
    assert sine["marker"]["symbol"] == "circle-open"
    assert sine["line"]["color"] == "rgba(255,127,14,1)"                     # C1
    # axhline: spans the axes' limits at its ordinate; axvline likewise
    np.testing.assert_allclose(decode_array(data[1]["x"]), fig.axes[0].get_xlim())
    assert decode_array(data[1]["y"]).tolist() == [0.5, 0.5]
    np.testing.assert_allclose(decode_array(data[3]["y"]), fig.axes[1].get_ylim())
    # the place of each axes, its scale and range, labels with units, the shared time axis
    assert layout["xaxis"]["domain"] == [round(pos[0].x0, 4), round(pos[0].x1, 4)]
    assert layout["yaxis2"]["domain"] == [round(pos[1].y0, 4), round(pos[1].y1, 4)]
    assert layout["yaxis2"]["type"] == "log"
    np.testing.assert_allclose(10 ** np.array(layout["yaxis2"]["range"]), fig.axes[1].get_ylim())
    assert layout["xaxis2"]["matches"] == "x" and layout["xaxis2"]["title"]["text"] == "time [s]"
    assert layout["xaxis"]["showticklabels"] is False          # hidden on the upper panel, as
    assert "showticklabels" not in layout["xaxis2"]           # matplotlib's shared axes do
    assert layout["yaxis2"]["dtick"] == 1                      # decades labelled
    assert "time [s]: %{x" in sine["hovertemplate"] and "x [mm]: %{y" in sine["hovertemplate"]
    texts = [a["text"] for a in layout["annotations"]]
    assert texts == ["two panels", "(a) panel", "note"]
    # legend: the labelled lines of the legend, once each; the unlabelled axvline not
    assert [d["showlegend"] for d in data] == [True, True, False, False]


def test_a_figure_of_many_long_lines_keeps_its_point_budget_and_every_peak():
    fig, axes = plt.subplots(2, 2)
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 30.0, 30_001)
    lines = [rng.standard_normal(t.size).cumsum() for _ in range(40)]
    for k, y in enumerate(lines):
        axes.flat[k % 4].plot(t, y)
    spec = figure_to_plotly(fig)
    plt.close(fig)
    kept = [decode_array(d["y"]) for d in spec["data"]]
    assert sum(v.size for v in kept) <= FIGURE_POINT_BUDGET + 2 * len(kept)
    assert all(MIN_POINTS_PER_LINE <= v.size <= 30_000 // 40 for v in kept)
    in_page_order = [lines[k] for a in range(4) for k in range(a, 40, 4)]   # axes by axes
    for y, v in zip(in_page_order, kept, strict=True):
        assert v.max() == pytest.approx(y.max(), rel=1e-6) and v.min() == pytest.approx(y.min(),
                                                                                         rel=1e-6)
    assert len(json.dumps(spec)) < 600_000


def test_bars_histograms_and_bands_stay_static_images():
    for draw in (lambda ax: ax.bar([0, 1], [1, 2]), lambda ax: ax.hist([1, 2, 2, 3]),
                 lambda ax: ax.fill_between([0, 1], [0, 1], [1, 2]),
                 lambda ax: ax.errorbar([0, 1], [1, 2], yerr=[0.1, 0.1])):
        fig, ax = plt.subplots()
        draw(ax)
        assert figure_to_plotly(fig) is None
        plt.close(fig)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 20_000), seed=st.integers(0, 2**31 - 1))
def test_thinning_keeps_every_extreme_and_only_actual_samples(n, seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.1, 1.0, n))
    y = rng.standard_normal(n).cumsum()
    tx, ty = thin_line(x, y)
    assert tx.size <= MAX_POINTS_PER_LINE and tx.size == ty.size
    assert tx[0] == x[0] and tx[-1] == x[-1]
    assert ty.max() == y.max() and ty.min() == y.min()
    idx = np.searchsorted(x, tx)                    # the kept points are samples, in order
    assert np.array_equal(x[idx], tx) and np.array_equal(y[idx], ty) and np.all(np.diff(idx) > 0)
    if n > MAX_POINTS_PER_LINE:   # every bucket's own extremes: a local peak is never lost
        edges = np.linspace(0, n, MAX_POINTS_PER_LINE // 2).astype(int)
        k = int(rng.integers(0, edges.size - 1))
        a, b = edges[k], edges[k + 1]
        if b > a:
            assert y[a:b].max() in ty and y[a:b].min() in ty


def test_the_png_carries_the_figure_and_stays_the_same_image(tmp_path):
    fig, _ = _two_panel_figure()
    expected = figure_to_plotly(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plain = buf.getvalue()
    save_figure(fig, tmp_path / "f.png")
    carried = (tmp_path / "f.png").read_bytes()
    assert read_from_png(carried) == json.loads(json.dumps(expected))
    assert read_from_png(plain) is None
    a, b = Image.open(io.BytesIO(plain)), Image.open(io.BytesIO(carried))
    b.load()                                        # the extra chunk's CRC is valid
    assert a.size == b.size and a.tobytes() == b.tobytes()
    with pytest.raises(ValueError, match="not a PNG"):
        embed_in_png(b"GIF89a", {})


def _folder(tmp_path: Path) -> Path:
    fig, _ = _two_panel_figure()
    save_figure(fig, tmp_path / "lines.png")
    fig, ax = plt.subplots()
    ax.bar([0, 1], [1, 2])
    save_figure(fig, tmp_path / "bars.png")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    save_figure(fig, tmp_path / "unnamed.png")
    (tmp_path / "REPORT.md").write_text(
        "# A job\n\nIntro with 1.25 mm and `lines.png` named inline.\n\n"
        "## Table <here>\n\n| a [mm] | b |\n|---|---|\n| 3.14 | **no** |\n\n"
        "![the bars](bars.png)\n\n## End\n\n1. first\n2. second\n", encoding="utf-8")
    return tmp_path


def test_the_page_holds_the_report_its_figures_where_named_and_nothing_outside(tmp_path):
    page = render_html_report(_folder(tmp_path))
    # the markdown's content, escaped, with the heading anchors in the contents
    assert "<h1 id=\"a-job\">A job</h1>" in page and "Table &lt;here&gt;" in page
    assert "<td>3.14</td>" in page and "<strong>no</strong>" in page
    assert 'href="#table-here"' in page and 'href="#run-manifest"' in page
    # figures: the inline mention links to a figure placed after its paragraph; the image
    # paragraph becomes the figure; the unnamed one goes to the closing Figures section
    assert page.index('id="figure-lines"') > page.index("named inline")
    assert page.index('id="figure-lines"') < page.index('<h2 id="table-here"')
    assert '<a href="#figure-lines"><code>lines.png</code></a>' in page
    assert page.index('id="figure-bars"') < page.index('id="end"')
    assert page.index('<section id="figures">') < page.index('id="figure-unnamed"')
    assert page.count("data:image/png;base64,") == 1                     # the bars only
    assert page.count('<script type="application/json"') == 2
    # self-contained: no element loads an address (plotly.js's own code aside, whose requests
    # the browser test aborts and records)
    markup = re.sub(r"(?s)<script>.*?</script>", "", page)
    for attr in ("src", "href"):
        for proto in ("http:", "https:", "//", "file:"):
            assert f'{attr}="{proto}' not in markup
    assert "default-src 'none'" in page
    with pytest.raises(HtmlReportError, match="no markdown report"):
        render_html_report(tmp_path / "nothing")


def test_simulate_writes_a_page_that_renders_in_chromium(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", str(PAPER), "--scenario", "ride_10", "--out", str(out),
                 "--set", "simulation.duration_s=8"]) == 0
    manifest = json.loads((out / "run.json").read_text())
    assert "report.html" in manifest["files"] and "REPORT.md" in manifest["files"]
    metrics = json.loads((out / "metrics.json").read_text())
    reading = check_report_page(out, expect_live={"response.png"}, probe_js=HOVER_AND_ZOOM_JS)
    # hovering names the line and both values with their units; the six time panels zoom
    # together
    assert reading.probe["hover"].startswith("passivetime [s]: ")
    assert "y [mm]: " in reading.probe["hover"]
    assert reading.probe["ranges"] == [[2, 4]] * 6
    for axis in ("x", "y"):
        q = metrics["ride_quality"][f"acc_floor_{axis}_m_s2"]
        row = table_row(reading, f"acc_floor_{axis}_m_s2")
        assert row[2] == f"{q['a95_peak_to_peak_mg']:.3f}"
        assert row[1] == f"{q['weighted_rms_mg']:.3f}"
    row = table_row(reading, "y_m")
    assert row[1] == f"{metrics['signals']['y_m']['max_abs_m'] * 1e3:.4g}" and row[2] == "mm"


def test_a_library_folder_without_manifest_still_gets_a_page(tmp_path):
    path = write_html_report(_folder(tmp_path))
    text = path.read_text()
    assert "No <code>run.json</code> in this folder" in text


def test_a_page_that_cannot_be_made_costs_the_page_only(tmp_path, monkeypatch, capsys):
    import elevdesign.report.html as html_mod

    def broken(folder, manifest=None):
        raise RuntimeError("no template")

    monkeypatch.setattr(html_mod, "write_html_report", broken)
    out = tmp_path / "run"
    assert main(["simulate", str(PAPER), "--scenario", "pulse_y", "--out", str(out),
                 "--set", "simulation.duration_s=2"]) == 0
    assert "report.html not written (RuntimeError: no template)" in capsys.readouterr().err
    manifest = json.loads((out / "run.json").read_text())
    assert "report.html" not in manifest["files"] and not (out / "report.html").exists()
    assert {"REPORT.md", "metrics.json", "response.png", "timeseries.csv"} <= set(manifest["files"])


def test_a_figure_the_converter_cannot_read_is_still_written_as_its_image(tmp_path, monkeypatch):
    import elevdesign.report.plotting as plotting

    def broken(fig):
        raise KeyError("artist")

    monkeypatch.setattr(plotting, "figure_to_plotly", broken)
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    with pytest.warns(UserWarning, match="f.png: no interactive form"):
        save_figure(fig, tmp_path / "f.png")
    assert read_from_png((tmp_path / "f.png").read_bytes()) is None


def test_the_html_command_renders_a_folder_again_and_refuses_a_non_output(tmp_path, capsys):
    folder = _folder(tmp_path / "job")
    assert main(["html", str(folder)]) == 0
    assert (folder / "report.html").is_file() and "wrote" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert main(["html", str(tmp_path / "empty")]) == 2
    assert "no markdown report" in capsys.readouterr().err
    assert main(["html", str(tmp_path / "nowhere")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_a_heading_never_takes_an_id_of_the_page_itself(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    save_figure(fig, tmp_path / "unnamed.png")
    (tmp_path / "REPORT.md").write_text("# Job\n\n## Figures\n\n## Run manifest\n\n"
                                        "## Report\n", encoding="utf-8")
    page = render_html_report(tmp_path)
    ids = re.findall(r'\bid="([^"]+)"', re.sub(r"(?s)<script>.*?</script>", "", page))
    assert len(ids) == len(set(ids)), sorted(ids)
    assert '<h2 id="figures-2">Figures</h2>' in page and 'href="#figures-2"' in page
