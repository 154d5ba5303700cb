"""Open a report.html in headless Chromium (Playwright driving Debian's ``chromium``) and
read back what a reader gets: console errors, requests that tried to leave the file, each
figure's rendering, the page's text.

Used by the tests of every job's HTML report. Chromium is looked for at ``CHROMIUM`` (the
environment variable) or ``/usr/bin/chromium``; without it the tests are skipped locally and
fail under ``CI=true`` (``.ci/run`` installs it).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from elevdesign.report.html import MARKDOWN_REPORTS

#: flags for a closed network (no background connections, no first-run, no GPU)
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--disable-dev-shm-usage"]


def chromium_path() -> str | None:
    """Chromium's executable, or None if it is not installed."""
    candidate = os.environ.get("CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    return candidate if Path(candidate).is_file() else None


def require_chromium() -> str:
    """Chromium's path; skip the test without it (fail under CI=true: CI installs it)."""
    path = chromium_path()
    if path is None:
        if os.environ.get("CI") == "true":
            pytest.fail("CI=true but Debian's chromium is not installed (.ci/run installs it)")
        pytest.skip("headless Chromium not installed (apt-get install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:                               # pragma: no cover - test extra missing
        pytest.fail("playwright is not installed (pip install -e '.[test]')")
    return path


@dataclass
class PageReading:
    """What the browser made of a page."""

    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    outside_requests: list[str] = field(default_factory=list)
    figures: list[dict] = field(default_factory=list)
    text: str = ""
    tables: list[list[list[str]]] = field(default_factory=list)
    toc: list[str] = field(default_factory=list)
    probe: object = None


_FIGURES_JS = """() => Array.from(document.querySelectorAll('figure')).map(f => {
  const img = f.querySelector('img');
  const plot = f.querySelector('div.plot');
  let paths = 0, width = 0, height = 0;
  if (plot) {
    paths = Array.from(plot.querySelectorAll('.scatterlayer .trace path.js-line, '
                                             + '.scatterlayer .trace path.point'))
      .filter(p => (p.getAttribute('d') || '').length > 10).length;
    const svg = plot.querySelector('svg.main-svg');
    if (svg) { width = svg.getBoundingClientRect().width; height = svg.getBoundingClientRect().height; }
  } else if (img) { width = img.naturalWidth; height = img.naturalHeight; }
  return {id: f.id, live: !!plot, paths: paths, width: width, height: height,
          traces: plot && plot.data ? plot.data.length : 0};
})"""

_TABLES_JS = """() => Array.from(document.querySelectorAll('article table')).map(t =>
  Array.from(t.querySelectorAll('tr')).map(r =>
    Array.from(r.querySelectorAll('th,td')).map(c => c.innerText.trim())))"""


def read_page(html_path: str | os.PathLike[str], screenshot: str | os.PathLike[str] | None = None,
              width: int = 1400, probe_js: str | None = None) -> PageReading:
    """Open ``html_path`` (a file URL) in headless Chromium and read it.

    Every request other than the page itself is aborted and recorded. Waits until each
    interactive figure has drawn its SVG. ``probe_js`` (a JS function, may be async) runs
    last; its result is :attr:`PageReading.probe`.
    """
    from playwright.sync_api import sync_playwright

    url = Path(html_path).resolve().as_uri()
    reading = PageReading()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=require_chromium(), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": width, "height": 900})
        page.on("console", lambda m: reading.console_errors.append(m.text)
                if m.type == "error" else None)
        page.on("pageerror", lambda e: reading.page_errors.append(str(e)))

        def route(r):
            if r.request.url == url or r.request.url.startswith("data:"):
                r.continue_()
            else:
                reading.outside_requests.append(r.request.url)
                r.abort()

        page.route("**/*", route)
        page.goto(url, wait_until="load")
        page.wait_for_function(
            "() => Array.from(document.querySelectorAll('div.plot')).every("
            "d => d.querySelector('svg.main-svg'))", timeout=60_000)
        reading.figures = page.evaluate(_FIGURES_JS)
        reading.tables = page.evaluate(_TABLES_JS)
        reading.text = page.evaluate(
            "() => { const figs = Array.from(document.querySelectorAll("
            "'article figure .plot, article figure img'));"
            " figs.forEach(f => f.style.display = 'none');"
            " const text = document.querySelector('article').innerText;"
            " figs.forEach(f => f.style.display = ''); return text; }")
        reading.toc = page.evaluate(
            "() => Array.from(document.querySelectorAll('nav.toc a')).map(a => "
            "a.getAttribute('href'))")
        if screenshot is not None:
            page.screenshot(path=str(screenshot), full_page=True)
        if probe_js is not None:
            reading.probe = page.evaluate(probe_js)
        browser.close()
    return reading


#: the largest page a bundled job may write (the issue's acceptance)
MAX_PAGE_BYTES = 5 * 1024 * 1024

_NUMBER = r"[-+]?\d+(?:[.,]\d+)*(?:[eE][-+]?\d+)?"


def markdown_numbers(markdown: str) -> list[str]:
    """Every number the markdown shows, list markers aside (``1.`` of an ordered list)."""
    import re

    text = re.sub(r"(?m)^\s*\d+\.\s", " ", markdown)
    text = re.sub(r"\]\([^)]*\)", "]", text)        # link targets are not shown
    return re.findall(_NUMBER, text)


def check_report_page(folder: str | os.PathLike[str], expect_live: set[str] = frozenset(),
                      screenshot: str | os.PathLike[str] | None = None,
                      probe_js: str | None = None) -> PageReading:
    """Open ``folder/report.html`` and check what every page must satisfy; return the reading.

    No console error, no script error, no request leaving the file; every PNG of the folder
    is a figure of the page, drawn (an interactive chart with at least one drawn line, or an
    image with pixels), those in ``expect_live`` interactive; every contents entry leads to
    an element; every number of the markdown report appears in the page's text; the page is
    under :data:`MAX_PAGE_BYTES`.
    """
    import collections
    import re

    folder = Path(folder)
    page = folder / "report.html"
    assert page.is_file(), f"{page} was not written"
    assert page.stat().st_size < MAX_PAGE_BYTES, f"{page}: {page.stat().st_size} bytes"
    reading = read_page(page, screenshot, probe_js=probe_js)
    assert reading.console_errors == [] and reading.page_errors == []
    assert reading.outside_requests == []
    def slug(stem: str) -> str:
        return re.sub(r"[^a-z0-9]+", "-", stem.lower()).strip("-")

    drawn = {f["id"].removeprefix("figure-"): f for f in reading.figures}
    assert sorted(drawn) == sorted(slug(p.stem) for p in folder.glob("*.png"))
    for name, fig in drawn.items():
        assert fig["width"] > 100 and fig["height"] > 100, (name, fig)
        if fig["live"]:
            assert fig["paths"] >= 1 and fig["traces"] >= 1, (name, fig)
    for name in expect_live:
        assert drawn[slug(Path(name).stem)]["live"], f"{name} should be interactive"
    markdown = next(folder / n for n in MARKDOWN_REPORTS
                    if (folder / n).is_file()).read_text(encoding="utf-8")
    want = collections.Counter(markdown_numbers(markdown))
    have = collections.Counter(re.findall(_NUMBER, reading.text))
    missing = want - have
    assert not missing, f"numbers of the markdown missing from the page: {dict(missing)}"
    assert reading.toc and all(anchor.startswith("#") for anchor in reading.toc)
    return reading


#: hover the 11th point of the first chart's last line, then zoom its first time axis to 2-4 s:
#: the hover text and every abscissa's range after the zoom
HOVER_AND_ZOOM_JS = """async () => {
  const gd = document.querySelector('div.plot');
  const k = gd.data.length - 1, tr = gd.data[k];
  Plotly.Fx.hover(gd, [{curveNumber: k, pointNumber: 10}], tr.xaxis + tr.yaxis);
  await new Promise(r => setTimeout(r, 300));
  const hover = Array.from(document.querySelectorAll('.hoverlayer .hovertext'))
    .map(e => e.textContent).join('|');
  await Plotly.relayout(gd, {'xaxis.range': [2, 4]});
  const ranges = Object.keys(gd._fullLayout).filter(n => /^xaxis[0-9]*$/.test(n))
    .map(n => gd._fullLayout[n].range);
  return {hover: hover, ranges: ranges};
}"""


def table_row(reading: PageReading, first_cell: str, header: str | None = None) -> list[str]:
    """The first row of the page's report tables whose first cell is ``first_cell`` (only in
    tables with a column named ``header``, if given)."""
    for table in reading.tables:
        if header is not None and (not table or header not in table[0]):
            continue
        for row in table:
            if row and row[0] == first_cell:
                return row
    raise AssertionError(f"no table row starts with {first_cell!r}"
                         + (f" in a table with a column {header!r}" if header else ""))
