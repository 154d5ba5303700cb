"""``report.html``: one self-contained page per job, for the design review.

:func:`write_html_report` turns a job's output folder into one HTML file that opens
anywhere without a network: the job's markdown report (``SPEC.md``, ``REPORT.md``,
``CERTIFICATE.md`` or ``STATIC.md``, rendered with markdown-it-py: every table, verdict and
assumption of it, word for word), its figures and its run manifest. A figure of lines (time
traces, sweeps) is drawn as an interactive Plotly chart -- zoom, pan, hover with units --
from the data its PNG carries (:mod:`elevdesign.report.interactive`); any other figure is
the PNG itself, embedded. Styles, Plotly's script (plotly.js basic bundle, MIT, shipped in
``elevdesign/report/assets``) and the figures are all inside the page; its
Content-Security-Policy forbids any request leaving it. A figure appears where the report
first names it (``![..](name.png)`` or `` `name.png` ``); one the text never names goes to a
closing "Figures" section. A table of contents lists the sections; the print style gives a
clean PDF from the browser's print.

The page is rendered from the same files the markdown reader sees, so the two cannot
disagree; the command line writes it last, with the manifest, before the folder is swapped
in (:meth:`elevdesign.run_output.StagedOutput.commit`).
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape
from markdown_it import MarkdownIt
from markdown_it.token import Token
from markupsafe import Markup

from ..atomic_io import write_text_atomic
from ..errors import ElevdesignError
from ..run_output import MANIFEST, package_version
from .interactive import read_from_png

__all__ = ["HTML_REPORT", "MARKDOWN_REPORTS", "PLOTLY_ASSET", "HtmlReportError",
           "render_html_report", "write_html_report"]

#: the page's file name in every output folder
HTML_REPORT = "report.html"
#: the markdown reports a folder may hold, in the order they are looked for
MARKDOWN_REPORTS = ("SPEC.md", "CERTIFICATE.md", "STATIC.md", "REPORT.md")
#: the bundled plotly.js (basic bundle: scatter and bar traces), MIT licence beside it
PLOTLY_ASSET = "plotly-basic-4.2.0.min.js"


#: element ids the template itself uses (the closing sections, the report's article)
_PAGE_IDS = ("report", "figures", "run-manifest")


class HtmlReportError(ElevdesignError, ValueError):
    """A folder the HTML report cannot be made from (no markdown report in it)."""


@dataclass(frozen=True)
class _Figure:
    """One figure of the page."""

    name: str
    index: int
    anchor: str
    caption: str
    interactive: dict | None
    png: bytes


def _slug(text: str, taken: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
    slug, k = base, 2
    while slug in taken:
        slug, k = f"{base}-{k}", k + 1
    taken.add(slug)
    return slug


def _markdown_file(folder: Path) -> Path:
    for name in MARKDOWN_REPORTS:
        if (folder / name).is_file():
            return folder / name
    raise HtmlReportError(f"{folder}: no markdown report ({', '.join(MARKDOWN_REPORTS)}) to "
                          "render; give an elevdesign output folder")


def _captions(tokens: list[Token]) -> dict[str, str]:
    """Figure captions the report gives: an image's alt text, or the text after a list
    item's leading `` `name.png`: ``."""
    captions: dict[str, str] = {}
    for tok in tokens:
        if tok.type != "inline" or not tok.children:
            continue
        kids = tok.children
        for k, child in enumerate(kids):
            if child.type == "image":
                src = str(child.attrGet("src") or "")
                captions.setdefault(src, child.content or "")
            elif (child.type == "code_inline" and child.content.endswith(".png") and k == 0
                  and len(kids) > 1 and kids[1].type == "text"
                  and kids[1].content.startswith(":")):
                rest = "".join(c.content for c in kids[1:] if c.type in ("text", "code_inline"))
                captions.setdefault(child.content, rest[1:].strip())
    return captions


def _own_title(interactive: dict | None) -> str:
    """A chart's own title (the figure's, else its first panel's), for a figure the report
    gives no caption."""
    if interactive is None:
        return ""
    texts = [a.get("text", "") for a in interactive["layout"].get("annotations", [])]
    return texts[0].replace("<br>", " ") if texts else ""


def _figure_html(fig: _Figure) -> str:
    caption = html.escape(fig.caption)
    name = html.escape(fig.name)
    index = fig.index
    if fig.interactive is not None:
        spec = json.dumps(fig.interactive, separators=(",", ":"), allow_nan=False)
        spec = spec.replace("</", "<\\/")
        body = (f'<div class="plot" id="plot-{index}" data-spec="spec-{index}" '
                f'data-name="{name}" role="img" aria-label="{caption or name}"></div>\n'
                f'<script type="application/json" id="spec-{index}">{spec}</script>')
        kind = "interactive: drag to zoom, double-click to reset, hover for values"
    else:
        data = base64.b64encode(fig.png).decode("ascii")
        body = f'<img src="data:image/png;base64,{data}" alt="{caption or name}">'
        kind = "static image"
    return (f'<figure id="{fig.anchor}" class="{"live" if fig.interactive else "static"}">'
            f'\n{body}\n<figcaption><code>{name}</code>{": " + caption if caption else ""} '
            f'<span class="kind">({kind})</span></figcaption>\n</figure>\n')


def _html_token(content: str) -> Token:
    tok = Token("html_block", "", 0)
    tok.content = content
    return tok


def _place_figures(tokens: list[Token], figures: dict[str, _Figure]) -> tuple[list[Token],
                                                                                list[str]]:
    """Insert each figure after the top-level block that first names it; a paragraph that
    is only the image becomes the figure. Returns the tokens and the figures left over."""
    out: list[Token] = []
    placed: set[str] = set()
    pending: list[str] = []
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if (tok.type == "paragraph_open" and tok.level == 0 and i + 2 < len(tokens)
                and tokens[i + 1].children
                and [c.type for c in tokens[i + 1].children if c.type != "softbreak"] == ["image"]):
            src = str(tokens[i + 1].children[0].attrGet("src") or "")
            if src in figures and src not in placed:
                out.append(_html_token(_figure_html(figures[src])))
                placed.add(src)
                i += 3
                continue
        if tok.type == "inline" and tok.children:
            kids = []
            for child in tok.children:
                name = child.content if child.type == "code_inline" else (
                    str(child.attrGet("src") or "") if child.type == "image" else "")
                if name in figures:
                    link = Token("html_inline", "", 0)
                    link.content = (f'<a href="#{figures[name].anchor}"><code>'
                                    f'{html.escape(name)}</code></a>')
                    kids.append(link)
                    if name not in placed and name not in pending:
                        pending.append(name)
                else:
                    kids.append(child)
            tok.children = kids
        out.append(tok)
        closes_block = tok.level == 0 and tok.nesting in (-1, 0) and tok.type != "inline"
        if closes_block and pending:
            for name in pending:
                if name not in placed:
                    out.append(_html_token(_figure_html(figures[name])))
                    placed.add(name)
            pending = []
        i += 1
    return out, [n for n in figures if n not in placed]


def _manifest_rows(manifest: dict) -> list[tuple[str, str]]:
    rows = []
    for key, value in manifest.items():
        if key == "files":
            continue
        if isinstance(value, list):
            value = " ".join(str(v) for v in value) if value else "--"
        rows.append((key, "--" if value is None else str(value)))
    return rows


def _file_rows(folder: Path, manifest: dict | None) -> list[tuple[str, str]]:
    names = list(manifest.get("files", [])) if manifest else []
    if not names:
        names = sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                       if p.is_file() and not p.name.startswith("."))
    rows = []
    for name in sorted(set(names) | {MANIFEST, HTML_REPORT} if manifest else set(names)):
        path = folder / name
        if name == HTML_REPORT:
            size = "this page"
        elif path.is_file():
            size = f"{path.stat().st_size / 1024:,.1f} KiB"
        elif name == MANIFEST:
            size = "the manifest above (written after this page)"
        elif path.is_dir():
            size = "folder"
        else:
            size = "--"
        rows.append((name, size))
    return rows


def render_html_report(folder: str | os.PathLike[str], manifest: dict | None = None) -> str:
    """The page of an output folder (module docstring), as text.

    Parameters
    ----------
    folder : path-like
        An elevdesign output folder: one markdown report and its figures.
    manifest : dict, optional
        The run manifest; default: the folder's ``run.json`` if there is one.

    Returns
    -------
    str
        The whole HTML document.

    Raises
    ------
    HtmlReportError
        The folder holds no markdown report.
    """
    folder = Path(folder)
    source = _markdown_file(folder)
    if manifest is None and (folder / MANIFEST).is_file():
        manifest = json.loads((folder / MANIFEST).read_text())
    md = MarkdownIt("commonmark", {"html": False, "linkify": False}).enable("table")
    tokens = md.parse(source.read_text(encoding="utf-8"))
    captions = _captions(tokens)
    taken = set(_PAGE_IDS)            # the template's own ids: no heading may take them
    figures: dict[str, _Figure] = {}
    for k, png in enumerate(sorted(folder.glob("*.png"))):
        data = png.read_bytes()
        interactive = read_from_png(data)
        figures[png.name] = _Figure(png.name, k, _slug("figure " + png.stem, taken),
                                    captions.get(png.name) or _own_title(interactive),
                                    interactive, data)
    title, toc = source.stem, []
    for k, tok in enumerate(tokens):
        if tok.type == "heading_open":
            text = tokens[k + 1].content
            if tok.tag == "h1" and title == source.stem:
                title = text
            anchor = _slug(text, taken)
            tok.attrSet("id", anchor)
            if tok.tag in ("h2", "h3"):
                toc.append((int(tok.tag[1]), anchor, text))
    tokens, leftover = _place_figures(tokens, figures)
    body = md.renderer.render(tokens, md.options, {})
    extra = "".join(_figure_html(figures[n]) for n in leftover)
    if leftover:
        toc.append((2, "figures", "Figures"))
    toc.append((2, "run-manifest", "Run manifest"))
    env = Environment(loader=PackageLoader("elevdesign.report", "templates"),
                      autoescape=select_autoescape(["html", "j2"]))
    plotly = ""
    if any(f.interactive is not None for f in figures.values()):
        plotly = (resources.files("elevdesign.report") / "assets" / PLOTLY_ASSET
                  ).read_text(encoding="utf-8")
    context: dict[str, Any] = {
        "title": title, "source": source.name, "toc": toc, "body": Markup(body),
        "extra_figures": Markup(extra), "manifest_rows": _manifest_rows(manifest or {}),
        "has_manifest": manifest is not None, "file_rows": _file_rows(folder, manifest),
        "version": package_version(), "plotly": Markup(plotly.replace("</script", "<\\/script")),
        "n_live": sum(f.interactive is not None for f in figures.values()),
        "n_static": sum(f.interactive is None for f in figures.values()),
    }
    return env.get_template("report.html.j2").render(**context)


def write_html_report(folder: str | os.PathLike[str], manifest: dict | None = None) -> Path:
    """Write ``report.html`` into an output folder (atomically): :func:`render_html_report`.

    Parameters
    ----------
    folder : path-like
        An elevdesign output folder.
    manifest : dict, optional
        The run manifest; default: the folder's ``run.json`` if there is one.

    Returns
    -------
    pathlib.Path
        The page.
    """
    path = Path(folder) / HTML_REPORT
    write_text_atomic(path, render_html_report(folder, manifest))
    return path
