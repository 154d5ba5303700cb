"""A matplotlib figure as a Plotly figure, for the HTML report's interactive charts.

:func:`figure_to_plotly` reads back what a plotting function drew -- every line's data,
colour, style, marker and label, every axes' position, limits, scale, title and labels --
and returns the equivalent Plotly figure (a JSON-able ``{"data", "layout"}`` dict), so that
the zoomable chart of the HTML report and the PNG beside it come from the same drawing and
cannot disagree. Only figures made of lines (``plot``, ``step``, ``axhline``, ``axvline``,
``semilogx``, ``loglog``) and text are converted: the time traces and the sweeps. A figure
with bars, histograms, filled bands or error bars returns ``None`` and stays a static image.

A long line is thinned for the page to the smallest and the largest sample of each of a
number of equal index buckets (actual samples at their actual abscissae: every peak is kept):
at most :data:`MAX_POINTS_PER_LINE` samples per line, and :data:`FIGURE_POINT_BUDGET` over a
figure's long lines together (a figure of many lines keeps fewer per line, never under
:data:`MIN_POINTS_PER_LINE`); the chart says so in its hover text. The CSV/JSON files keep
every sample.

:func:`embed_in_png` / :func:`read_from_png` carry the Plotly figure inside the PNG it was
drawn with (one compressed ``zTXt`` chunk), so a report folder holds everything the HTML
writer needs and an image can never be paired with another image's data.
"""

from __future__ import annotations

import base64
import json
import struct
import textwrap
import zlib
from itertools import pairwise
from typing import Any

import numpy as np
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

__all__ = ["MAX_POINTS_PER_LINE", "FIGURE_POINT_BUDGET", "MIN_POINTS_PER_LINE", "PNG_KEYWORD",
           "figure_to_plotly", "thin_line", "embed_in_png", "read_from_png", "decode_array"]

#: a drawn line with more samples than this is thinned (min and max per bucket) for the page
MAX_POINTS_PER_LINE = 2000
#: samples of all thinned lines of one figure together (about 320 kB on the page): a figure of
#: many long lines keeps fewer per line, never under :data:`MIN_POINTS_PER_LINE`
FIGURE_POINT_BUDGET = 30_000
#: the fewest samples a thinned line keeps
MIN_POINTS_PER_LINE = 400
#: arrays at least this long are written as base64 float32 (Plotly's typed-array form)
_TYPED_ARRAY_FROM = 64
#: the PNG text chunk holding the figure
PNG_KEYWORD = "elevdesign:plotly"
#: a figure title's line is wrapped beyond this many characters
_TITLE_CHARS = 120
#: screen pixels per inch of the page (CSS)
_PX_PER_INCH = 96.0
_PX_PER_PT = _PX_PER_INCH / 72.0

_DASH = {"-": "solid", "solid": "solid", "--": "dash", "dashed": "dash", ":": "dot",
         "dotted": "dot", "-.": "dashdot", "dashdot": "dashdot"}
_SYMBOL = {"o": "circle", ".": "circle", "s": "square", "^": "triangle-up",
           "v": "triangle-down", "<": "triangle-left", ">": "triangle-right", "d": "diamond-tall",
           "D": "diamond", "x": "x-thin", "+": "cross-thin", "*": "star", "p": "pentagon",
           "h": "hexagon"}
_SHAPE = {"default": "linear", "steps": "hv", "steps-post": "hv", "steps-pre": "vh",
          "steps-mid": "hvh"}


def thin_line(x: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS_PER_LINE
              ) -> tuple[np.ndarray, np.ndarray]:
    """The samples of a line kept for drawing: all of them up to ``max_points``; beyond, the
    first, the last and, in each of ``max_points // 2`` equal index buckets, the smallest and
    the largest ``y`` (in their original order).

    Parameters
    ----------
    x, y : numpy.ndarray
        The line's abscissae and ordinates (same length).
    max_points : int
        Most samples to keep (at least 4).

    Returns
    -------
    tuple of numpy.ndarray
        The kept ``x`` and ``y``: actual samples, so every extreme of ``y`` survives.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = y.size
    if n <= max_points:
        return x, y
    buckets = max(max_points // 2 - 1, 1)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    finite = np.isfinite(y)
    lo = np.where(finite, y, np.inf)
    hi = np.where(finite, y, -np.inf)
    keep = [0, n - 1]
    for a, b in pairwise(edges):
        if b > a:
            keep += [a + int(np.argmin(lo[a:b])), a + int(np.argmax(hi[a:b]))]
    idx = np.unique(np.asarray(keep))
    return x[idx], y[idx]


def _array(values: np.ndarray) -> Any:
    """An array in Plotly's JSON: a list when short, base64 float32 when long."""
    v = np.asarray(values, float)
    if v.size < _TYPED_ARRAY_FROM or not np.all(np.isfinite(v)):
        return [None if not np.isfinite(e) else float(f"{e:.7g}") for e in v]
    return {"dtype": "f4", "bdata": base64.b64encode(v.astype("<f4").tobytes()).decode("ascii")}


def decode_array(value: Any) -> np.ndarray:
    """A Plotly JSON array (a list or a ``{"dtype", "bdata"}`` typed array) as numbers.

    Parameters
    ----------
    value : list or dict
        What :func:`figure_to_plotly` wrote for ``x`` or ``y``.
    """
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype="<" + value["dtype"]
                             ).astype(float)
    return np.array([np.nan if v is None else v for v in value], float)


def _colour(c: Any, alpha: float | None = None) -> str:
    r, g, b, a = mcolors.to_rgba(c, alpha)
    return f"rgba({round(r * 255)},{round(g * 255)},{round(b * 255)},{a:.3g})"


def _convertible(ax: Axes) -> bool:
    """True if every artist of ``ax`` is a line or a text (legend and axes furniture aside)."""
    if ax.patches or ax.collections or ax.images or ax.tables or ax.artists or ax.containers:
        return False
    return all(t.get_transform() in (ax.transData, ax.transAxes) for t in ax.texts)


def _axis_label(ax: Axes, which: str) -> str:
    """The axis label, or that of an axes sharing this axis (shared time axes label the bottom
    row only)."""
    own = ax.get_xlabel() if which == "x" else ax.get_ylabel()
    if own:
        return own
    group = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    for other in group.get_siblings(ax):
        label = other.get_xlabel() if which == "x" else other.get_ylabel()
        if label:
            return label
    return ""


def _line_xy(line: Line2D, ax: Axes) -> tuple[np.ndarray, np.ndarray] | None:
    """The line in data coordinates: ``axhline``/``axvline`` span the axes' limits."""
    x = np.asarray(line.get_xdata(), float)
    y = np.asarray(line.get_ydata(), float)
    transform = line.get_transform()
    if transform == ax.transData:
        return x, y
    if transform == ax.get_yaxis_transform():        # axhline: x in axes fraction
        return _fraction_to_data(x, ax.get_xlim(), ax.get_xscale()), y
    if transform == ax.get_xaxis_transform():        # axvline: y in axes fraction
        return x, _fraction_to_data(y, ax.get_ylim(), ax.get_yscale())
    return None


def _fraction_to_data(frac: np.ndarray, lim: tuple[float, float], scale: str) -> np.ndarray:
    lo, hi = lim
    if scale == "log":
        return 10 ** (np.log10(lo) + frac * (np.log10(hi) - np.log10(lo)))
    return lo + frac * (hi - lo)


def _trace(line: Line2D, ax: Axes, suffix: str, xlabel: str, ylabel: str,
           max_points: int) -> dict | None:
    xy = _line_xy(line, ax)
    if xy is None:
        return None
    x, y = xy
    n_drawn = y.size
    x, y = thin_line(x, y, max_points)
    label = str(line.get_label())
    name = "" if label.startswith("_") else label
    dash = _DASH.get(str(line.get_linestyle()))
    marker = str(line.get_marker())
    symbol = _SYMBOL.get(marker)
    mode = "+".join(m for m, on in (("lines", dash is not None), ("markers", symbol is not None))
                    if on) or "lines"
    alpha = line.get_alpha()
    trace: dict[str, Any] = {
        "type": "scatter", "mode": mode, "x": _array(x), "y": _array(y),
        "xaxis": "x" + suffix, "yaxis": "y" + suffix, "name": name,
        "line": {"color": _colour(line.get_color(), alpha),
                 "width": round(float(line.get_linewidth()) * _PX_PER_PT, 2),
                 "dash": dash or "solid",
                 "shape": _SHAPE.get(str(line.get_drawstyle()), "linear")},
    }
    if symbol is not None:
        face = line.get_markerfacecolor()
        is_open = isinstance(face, str) and face.lower() == "none"
        trace["marker"] = {"symbol": symbol + ("-open" if is_open and "thin" not in symbol
                                                else ""),
                           "size": round(float(line.get_markersize()) * _PX_PER_PT, 2),
                           "color": _colour(line.get_markeredgecolor() if is_open else face,
                                            alpha)}
    thinned = "" if n_drawn == y.size else (f"<br>(page: {y.size} of {n_drawn} samples, "
                                            "min/max per bucket)")
    head = f"{name}<br>" if name else ""
    trace["hovertemplate"] = (f"{head}{xlabel or 'x'}: %{{x:.5~g}}<br>{ylabel or 'y'}: "
                              f"%{{y:.5~g}}{thinned}<extra></extra>")
    return trace


def _axis(ax: Axes, which: str, domain: tuple[float, float], anchor: str, label: str) -> dict:
    scale = ax.get_xscale() if which == "x" else ax.get_yscale()
    lo, hi = ax.get_xlim() if which == "x" else ax.get_ylim()
    log = scale == "log"
    axis: dict[str, Any] = {
        "domain": [round(domain[0], 4), round(domain[1], 4)], "anchor": anchor,
        "type": "log" if log else "linear",
        "range": [float(np.log10(lo)), float(np.log10(hi))] if log else [float(lo), float(hi)],
        "title": {"text": label, "font": {"size": 11}, "standoff": 4},
        "showgrid": True, "gridcolor": "rgba(0,0,0,0.12)", "zeroline": False,
        "linecolor": "black", "mirror": True, "ticks": "outside", "automargin": False,
        "exponentformat": "power" if log else "B",
    }
    params = (ax.xaxis if which == "x" else ax.yaxis).get_tick_params()
    sides = ("labelbottom", "labeltop") if which == "x" else ("labelleft", "labelright")
    if not any(params.get(side, side in ("labelbottom", "labelleft")) for side in sides):
        axis["showticklabels"] = False                        # an inner panel of shared axes
    if log and abs(np.log10(hi) - np.log10(lo)) >= 1.0:      # label the decades only
        axis["dtick"] = 1
    return axis


def figure_to_plotly(fig: Figure) -> dict | None:
    """The Plotly figure (``{"data": [...], "layout": {...}}``) equivalent to ``fig``.

    Each axes keeps its place on the figure (its position as a fraction of the figure becomes
    the Plotly axis domain), its limits and scales, title and axis labels (with their units),
    and a shared abscissa stays shared (zooming one time panel zooms all). Lines keep colour,
    width, dash, marker and drawing style; a legend entry appears once per label and toggles
    that label in every panel. Hovering shows the line's label and both coordinates with the
    axis labels.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A laid-out figure (after ``tight_layout``), before it is closed.

    Returns
    -------
    dict or None
        The Plotly figure, or None if the figure holds anything but lines and text (bars,
        histograms, bands, error bars, images): such a figure stays a static image.
    """
    axes = [ax for ax in fig.axes if ax.get_visible()]
    if not axes or not all(_convertible(ax) for ax in axes):
        return None
    _, height_in = fig.get_size_inches()
    data: list[dict] = []
    layout: dict[str, Any] = {
        "height": round(float(height_in) * _PX_PER_INCH),
        "margin": {"l": 8, "r": 8, "t": 8, "b": 8}, "showlegend": False,
        "paper_bgcolor": "white", "plot_bgcolor": "white", "hovermode": "closest",
        "font": {"family": "DejaVu Sans, Arial, sans-serif", "size": 11}, "annotations": [],
    }
    title = fig.get_suptitle()
    if title:        # long lines wrapped: a page is narrower than matplotlib's tight canvas
        title = "<br>".join(textwrap.fill(line, _TITLE_CHARS).replace("\n", "<br>")
                            for line in title.split("\n"))
        layout["annotations"].append({"text": title, "xref": "paper",
                                      "yref": "paper", "x": 0.5, "y": 1.0, "xanchor": "center",
                                      "yanchor": "top", "showarrow": False,
                                      "font": {"size": 13}})
    lengths = [np.size(line.get_ydata()) for ax in axes for line in ax.get_lines()
               if line.get_visible()]
    long_lines = sum(n > MIN_POINTS_PER_LINE for n in lengths)
    max_points = int(np.clip(FIGURE_POINT_BUDGET // max(long_lines, 1), MIN_POINTS_PER_LINE,
                             MAX_POINTS_PER_LINE))
    seen_names: set[str] = set()
    legend_names = {str(t.get_text()) for ax in axes if ax.get_legend() is not None
                    for t in ax.get_legend().get_texts()}
    index_of = {id(ax): k for k, ax in enumerate(axes)}
    for k, ax in enumerate(axes):
        suffix = "" if k == 0 else str(k + 1)
        pos = ax.get_position()
        xlabel, ylabel = _axis_label(ax, "x"), _axis_label(ax, "y")
        layout["xaxis" + suffix] = _axis(ax, "x", (pos.x0, pos.x1), "y" + suffix, ax.get_xlabel())
        layout["yaxis" + suffix] = _axis(ax, "y", (pos.y0, pos.y1), "x" + suffix, ax.get_ylabel())
        for which in ("x", "y"):
            group = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
            first = min((index_of[id(o)] for o in group.get_siblings(ax) if id(o) in index_of),
                        default=k)
            if first != k:
                layout[which + "axis" + suffix]["matches"] = which + ("" if first == 0
                                                                      else str(first + 1))
        if ax.get_title():
            layout["annotations"].append({
                "text": ax.get_title(), "xref": "paper", "yref": "paper",
                "x": (pos.x0 + pos.x1) / 2, "y": pos.y1, "xanchor": "center",
                "yanchor": "bottom", "showarrow": False, "font": {"size": 12}})
        for text in ax.texts:
            in_axes = text.get_transform() == ax.transAxes
            tx, ty = text.get_position()
            layout["annotations"].append({
                "text": text.get_text(), "showarrow": False,
                "xref": "paper" if in_axes else "x" + suffix,
                "yref": "paper" if in_axes else "y" + suffix,
                "x": pos.x0 + tx * (pos.x1 - pos.x0) if in_axes else tx,
                "y": pos.y0 + ty * (pos.y1 - pos.y0) if in_axes else ty,
                "font": {"color": _colour(text.get_color())}})
        for line in ax.get_lines():
            if not line.get_visible():
                continue
            trace = _trace(line, ax, suffix, xlabel, ylabel, max_points)
            if trace is None:
                return None
            name = trace["name"]
            trace["legendgroup"] = name or f"_{k}_{len(data)}"
            trace["showlegend"] = bool(name) and name in legend_names and name not in seen_names
            if trace["showlegend"]:
                seen_names.add(name)
            data.append(trace)
    if seen_names:
        layout["showlegend"] = True
        layout["legend"] = {"orientation": "h", "x": 0.0, "xanchor": "left", "y": -0.02,
                            "yanchor": "top", "font": {"size": 10},
                            "bgcolor": "rgba(255,255,255,0.8)"}
        rows = int(np.ceil(len(seen_names) / 4))
        layout["margin"]["b"] = 8 + 22 * rows
        layout["height"] += 22 * rows
    return {"data": data, "layout": layout}


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return (struct.pack(">I", len(payload)) + kind + payload
            + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF))


def embed_in_png(png: bytes, figure: dict) -> bytes:
    """``png`` with ``figure`` (JSON, zlib-compressed) in a ``zTXt`` chunk before ``IEND``.

    Parameters
    ----------
    png : bytes
        A PNG file.
    figure : dict
        The Plotly figure.
    """
    if png[:8] != b"\x89PNG\r\n\x1a\n" or png[-12:-8] != b"\x00\x00\x00\x00":
        raise ValueError("embed_in_png: not a PNG file ending in an IEND chunk")
    text = json.dumps(figure, separators=(",", ":"), allow_nan=False).encode("utf-8")
    payload = PNG_KEYWORD.encode("latin-1") + b"\x00\x00" + zlib.compress(text, 9)
    return png[:-12] + _chunk(b"zTXt", payload) + png[-12:]


def read_from_png(png: bytes) -> dict | None:
    """The Plotly figure :func:`embed_in_png` put in ``png``, or None if it has none.

    Parameters
    ----------
    png : bytes
        A PNG file.
    """
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("read_from_png: not a PNG file")
    pos, key = 8, PNG_KEYWORD.encode("latin-1") + b"\x00"
    while pos + 8 <= len(png):
        length, kind = struct.unpack(">I4s", png[pos:pos + 8])
        body = png[pos + 8:pos + 8 + length]
        if kind == b"zTXt" and body.startswith(key):
            return json.loads(zlib.decompress(body[len(key) + 1:]).decode("utf-8"))
        if kind == b"IEND":
            break
        pos += 12 + length
    return None
