"""Every figure elevdesign writes. Matplotlib with the non-interactive Agg backend.

Quantities are SI inside; figures show convenient scales (mm, mrad, m/s^2) and
say the unit on every axis.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..analysis.ride_quality import wd_filter
from ..atomic_io import write_bytes_atomic
from ..model.car_model import BODY_INPUTS as BODY_INPUT_NAMES
from ..model.signals import signal
from ..sim.results import SimulationResult
from ..studies.sweeps import SweepResult
from ..units import MG_M_S2
from .interactive import embed_in_png, figure_to_plotly

__all__ = ["Trace", "plot_six_panel", "plot_sweep", "plot_floor_acceleration",
           "plot_objective_vs_load", "plot_controller_traces", "plot_cost_ratios",
           "plot_certificate", "plot_static_strokes", "plot_pareto", "finish_figure",
           "save_figure", "plot_distributions", "plot_tornado", "plot_placement"]

#: displacements and rotations below this (m, rad) are round-off, drawn as zero
NUMERICAL_ZERO = 1e-12

_PANELS = (
    ("excitation", "(a) rail excitation at the shoes", "rail displacement [mm]", 1e3),
    ("yaw_rad", "(b) yaw", "yaw [mrad]", 1e3),
    ("tilt_rad", "(c) tilt", "tilt [mrad]", 1e3),
    ("pitch_rad", "(d) pitch", "pitch [mrad]", 1e3),
    ("x_m", "(e) car displacement x", "x [mm]", 1e3),
    ("y_m", "(f) car displacement y", "y [mm]", 1e3),
)


@dataclass(frozen=True)
class Trace:
    """One run to draw: a result, which case/scenario, and its legend label."""

    result: SimulationResult
    label: str
    case: int = 0
    scenario: int = 0


def finish_figure(fig: plt.Figure, path: str | os.PathLike[str], title: str = "") -> None:
    """Title (if any), tight layout, then :func:`save_figure`."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def save_figure(fig: plt.Figure, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """Render ``fig`` to PNG and write it atomically; the figure is closed.

    A figure of lines (time traces, sweeps) also carries its interactive Plotly form inside
    the PNG (:func:`~elevdesign.report.interactive.embed_in_png`), which the HTML report
    draws instead of the image.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    try:
        interactive = figure_to_plotly(fig)
    except Exception as exc:        # the PNG is right either way: the page shows it static
        warnings.warn(f"{Path(path).name}: no interactive form for the HTML report "
                      f"({type(exc).__name__}: {exc}); it is shown as the image", stacklevel=2)
        interactive = None
    plt.close(fig)
    png = buf.getvalue()
    write_bytes_atomic(path, png if interactive is None else embed_in_png(png, interactive))


def plot_six_panel(traces: Sequence[Trace], path: str | os.PathLike[str],
                   title: str = "") -> None:
    """The paper's Fig. 4 layout: excitation, yaw, tilt, pitch, x, y against time.

    The excitation panel draws every rail input that is not zero throughout
    (of the first trace), or its body loads for an aerodynamic scenario. A signal that stays
    below :data:`NUMERICAL_ZERO` (m or rad: round-off) is drawn flat at zero.

    Parameters
    ----------
    traces : sequence of Trace
        The runs to draw, one line each.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    first = traces[0]
    for ax, (key, panel_title, ylabel, scale) in zip(axes.ravel(), _PANELS, strict=True):
        if key == "excitation":
            body = [n for n in first.result.input_names if n in BODY_INPUT_NAMES
                    and np.any(first.result.signal(n, first.case, first.scenario) != 0)]
            if body:    # an aerodynamic scenario: the loads on the car, not the rails
                panel_title, ylabel = "(a) body loads on the car", "force [N], moment [N m]"
            drawn = False
            for name in body or [n for n in first.result.input_names
                                 if signal(n).kind == "rail"]:
                series = first.result.signal(name, first.case, first.scenario)
                if np.any(series != 0):
                    label = name if body else signal(name).location
                    ax.plot(first.result.time_s, series * (1.0 if body else scale), label=label)
                    drawn = True
            if drawn:
                ax.legend(fontsize=8, loc="upper right", ncol=2)
        else:
            for tr in traces:
                series = tr.result.signal(key, tr.case, tr.scenario)
                if np.abs(series).max() < NUMERICAL_ZERO:   # round-off, not motion
                    series = np.zeros_like(series)
                ax.plot(tr.result.time_s, series * scale, label=tr.label, lw=1.0)
            if len(traces) > 1:
                ax.legend(fontsize=8, loc="upper right")
        ax.set_title(panel_title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    finish_figure(fig, path, title)


_SWEEP_PANELS = (
    ("max_x_m", "(a) max displacement x", "max |x| [mm]", 1e3),
    ("max_y_m", "(b) max displacement y", "max |y| [mm]", 1e3),
    ("max_acc_x_m_s2", "(c) peak acceleration x (centre of mass)", "max |a_x| [m/s^2]", 1.0),
    ("max_acc_y_m_s2", "(d) peak acceleration y (centre of mass)", "max |a_y| [m/s^2]", 1.0),
    ("iae_x_m_s", "(e) cumulative displacement x (IAE)", "IAE x [mm s]", 1e3),
    ("iae_y_m_s", "(f) cumulative displacement y (IAE)", "IAE y [mm s]", 1e3),
)


def plot_sweep(sweep: SweepResult, path: str | os.PathLike[str], title: str = "",
               reference: SweepResult | None = None) -> None:
    """The paper's Figs 7-8 / 11-12 layout: six metrics against the swept parameter,
    one curve per load; ``reference`` (e.g. the passive sweep) is drawn dashed.

    Parameters
    ----------
    sweep : SweepResult
        The sweep to draw.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    reference : SweepResult, optional
        A second sweep drawn dashed (e.g. the passive car).
    """
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    is_ke = sweep.parameter == "ke_N_m"
    xs = sweep.values / (1e4 if is_ke else 1.0)
    xlabel = "shoe stiffness ke [1e4 N/m]" if is_ke else "shoe damping ce [N s/m]"
    for ax, (key, panel_title, ylabel, scale) in zip(axes.ravel(), _SWEEP_PANELS, strict=True):
        for k, load in enumerate(sweep.loads_kg):
            line, = ax.plot(xs, sweep.metrics[key][k] * scale, "o-", ms=3,
                            label=f"{load:.0f} kg")
            if reference is not None:
                ax.plot(xs, reference.metrics[key][k] * scale, "--", color=line.get_color(),
                        lw=0.8)
        ax.set_title(panel_title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if not is_ke:
            ax.set_xscale("log")
    axes[0, 0].legend(title="load", fontsize=8, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)
    if title:
        fig.suptitle(title + ("  (dashed: passive)" if reference is not None else ""))
    fig.tight_layout()
    save_figure(fig, path)


def plot_floor_acceleration(traces: Sequence[Trace], path: str | os.PathLike[str],
                            title: str = "") -> None:
    """Wd-weighted floor acceleration in x and y (mg) against time, one line per trace.

    Parameters
    ----------
    traces : sequence of Trace
        The runs to draw, one line each.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for ax, axis in zip(axes, ("x", "y"), strict=True):
        for tr in traces:
            t = tr.result.time_s
            a = tr.result.signal(f"acc_floor_{axis}_m_s2", tr.case, tr.scenario)
            ax.plot(t, wd_filter(a, float(t[1] - t[0])) / MG_M_S2, lw=0.8, label=tr.label)
        ax.set_ylabel(f"Wd-weighted floor acc. {axis} [mg]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    finish_figure(fig, path, title)


def plot_objective_vs_load(curves: dict[str, tuple[Sequence[float], Sequence[float]]],
                           path: str | os.PathLike[str], title: str = "",
                           design_loads: Sequence[float] = ()) -> None:
    """Verified objective against passenger load, one line per design.

    Parameters
    ----------
    curves : dict[str, tuple[sequence of float, sequence of float]]
        Label -> (loads in kg, verified worst objective).
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    design_loads : sequence of float
        Loads the optimiser saw, kg (marked).
    """
    fig, ax = plt.subplots(figsize=(8, 4.5))
    styles = ["o-", "s--", "^:", "d-.", "x-"]  # distinct, so coinciding designs stay visible
    for k, (label, (loads, values)) in enumerate(curves.items()):
        ax.plot(loads, values, styles[k % len(styles)], ms=4, mfc="none", label=label)
    for load in design_loads:
        ax.axvline(load, color="0.8", lw=0.8, zorder=0)
    ax.set_xlabel("passenger load [kg]  (grey: design loads)")
    ax.set_ylabel("objective [-] (baseline at nominal load = sum of weights)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    save_figure(fig, path)


def plot_controller_traces(traces: Sequence[Trace], path: str | os.PathLike[str],
                           title: str = "", force_names: Sequence[str] = ("force_x1_N",
                                                                          "force_y1_N")) -> None:
    """Car displacement x, y (mm) and the applied motor force commands (N) against time,
    one line per controller.

    Parameters
    ----------
    traces : sequence of Trace
        The runs to draw, one line each.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    force_names : sequence of str
        Force inputs to draw (the first two).
    """
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    panels = [("x_m", "car displacement x [mm]", 1e3), ("y_m", "car displacement y [mm]", 1e3)]
    panels += [(n, f"motor force command {signal(n).location} [N]", 1.0) for n in force_names[:2]]
    for ax, (name, label, scale) in zip(axes.ravel(), panels, strict=False):
        for k, tr in enumerate(traces):
            if signal(name).kind == "force" and name not in tr.result.input_names:
                continue
            y = tr.result.signal(name, tr.case, tr.scenario)
            ax.plot(tr.result.time_s, y * scale, lw=1.6 if k == 0 else 0.9,
                    ls="--" if tr.label.startswith("clairvoyant") else "-", label=tr.label)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    finish_figure(fig, path, title)


def plot_cost_ratios(ratios: dict[str, dict[str, dict[float, float]]],
                     path: str | os.PathLike[str], title: str = "") -> None:
    """Cost / clairvoyant bound per controller (bars: loads), one panel per scenario.

    ``ratios[scenario][controller label][load_kg]`` is the ratio (>= 1).

    Parameters
    ----------
    ratios : dict[str, dict[str, dict of float to float]]
        Controller -> scenario -> load (kg) -> cost over the clairvoyant bound.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    n = len(ratios)
    labels: list[str] = []                 # every controller of any panel, in order, one row
    for by_ctrl in ratios.values():
        labels += [c for c in by_ctrl if c not in labels]
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n + 3.5, 1.2 + 0.36 * len(labels)),
                             sharey=True, squeeze=False)
    for ax, (scenario, by_ctrl) in zip(axes[0], ratios.items(), strict=True):
        loads = sorted({load for v in by_ctrl.values() for load in v})
        height = 0.8 / max(len(loads), 1)
        for j, load in enumerate(loads):
            vals = [by_ctrl.get(c, {}).get(load, np.nan) for c in labels]
            ax.barh(np.arange(len(labels)) + (j - (len(loads) - 1) / 2) * height, vals, height,
                    label=f"{load:g} kg")
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_yticks(np.arange(len(labels)))
        ax.set_yticklabels(labels, fontsize=7)
        ax.set_ylim(len(labels) - 0.5, -0.5)
        ax.set_title(scenario, fontsize=9)
        ax.set_xlabel("cost / clairvoyant bound [-]\n(log; 1 = physically best)", fontsize=8)
        ax.grid(True, axis="x", which="both", alpha=0.3)
    handles, names = axes[0, 0].get_legend_handles_labels()   # below the panels, off the bars
    fig.legend(handles, names, fontsize=7, title="load", loc="upper center",
               ncol=max(len(names), 1), bbox_to_anchor=(0.5, 0.0))
    finish_figure(fig, path, title)


def plot_ride_a95(a95: dict[str, dict[str, dict[float, tuple[float, float, float]]]],
                  path: str | os.PathLike[str], title: str = "",
                  protocol: str = "") -> None:
    """Ride A95 per controller: mean (bar), spread (error bar: one standard deviation) and
    worst (marker) over the ride protocol's realisations, one panel per axis, bars by load.

    Parameters
    ----------
    a95 : dict
        ``a95[axis][controller label][load_kg] = (mean, std, worst)``, mg.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    protocol : str
        The protocol, for the axis label (e.g. ``"5 rail realisations x 30 s"``).
    """
    n_ctrl = max((len(v) for v in a95.values()), default=1)
    fig, axes = plt.subplots(1, len(a95), figsize=(5.0 * len(a95) + 3.5, 1.2 + 0.42 * n_ctrl),
                             sharey=True, squeeze=False)
    for ax, (axis, by_ctrl) in zip(axes[0], a95.items(), strict=True):
        labels = list(by_ctrl)
        loads = sorted({load for v in by_ctrl.values() for load in v})
        height = 0.8 / max(len(loads), 1)
        for j, load in enumerate(loads):     # controllers top to bottom in the given order
            y = np.arange(len(labels)) + (j - (len(loads) - 1) / 2) * height
            vals = np.array([by_ctrl[c].get(load, (np.nan,) * 3) for c in labels])
            bars = ax.barh(y, vals[:, 0], height, xerr=vals[:, 1], capsize=2,
                           label=f"{load:g} kg")
            ax.plot(vals[:, 2], y, "<", color=bars.patches[0].get_facecolor(), ms=4)
        ax.set_yticks(np.arange(len(labels)))
        ax.set_yticklabels(labels, fontsize=7)
        ax.set_ylim(len(labels) - 0.5, -0.5)
        ax.set_title(f"floor {axis}", fontsize=9)
        ax.set_xlabel("Wd-weighted A95 peak-to-peak [mg]")
        ax.grid(True, axis="x", alpha=0.3)
    handles, names = axes[0, 0].get_legend_handles_labels()   # below the panels, off the bars
    fig.legend(handles, names, fontsize=7, title="load", loc="upper center",
               ncol=max(len(names), 1), bbox_to_anchor=(0.5, 0.0))
    note = "bars: mean, error bars: +/-1 std, triangles: worst realisation"
    finish_figure(fig, path, f"{title}\n{note}" + (f" ({protocol})" if protocol else ""))


def plot_certificate(loads_kg: Sequence[float], panels: Sequence[tuple],
                     path: str | os.PathLike[str], title: str = "") -> None:
    """True norm against load (python-control) with the certified bound over the envelope.

    ``panels``: ``(label, true values, bound or None, unit[, truth label[, steps[, note]]])``
    per norm: ``steps`` the bound of each load interval ``(lo_kg, hi_kg, bound)`` (an
    interval certificate; drawn as steps), ``note`` what to write where there is no bound.

    Parameters
    ----------
    loads_kg : sequence of float
        Passenger loads, kg.
    panels : sequence of tuple
        (title, true norm at each load, certified bound or None, unit, and optionally what
        the true values are -- default "true norm (python-control)" --, the bounds of load
        intervals and the text for no bound -- default "no certificate") per panel.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        label, values, bound, unit = panel[:4]
        truth = panel[4] if len(panel) > 4 else "true norm (python-control)"
        steps = panel[5] if len(panel) > 5 else []
        note = panel[6] if len(panel) > 6 else "no certificate"
        ax.plot(loads_kg, values, "o-", ms=4, label=truth)
        finite = [(lo, hi, b) for lo, hi, b in steps if b is not None and np.isfinite(b)]
        for i, (lo, hi, b) in enumerate(finite):
            ax.plot([lo, hi], [b, b], color="C1", lw=3, zorder=3,
                    label="certified bound of each load interval" if i == 0 else None)
        for lo, _hi, _b in steps[1:]:
            ax.axvline(lo, color="0.6", lw=0.8, ls=":")
        if bound is not None:
            ax.axhline(bound, color="C3", lw=1.0 if finite else 1.5, ls="--" if finite else "-",
                       zorder=4, label=f"certified bound {bound:.4g}"
                       + (" (the envelope's)" if finite else ""))
        else:
            ax.text(0.5, 0.9, note, transform=ax.transAxes, ha="center", color="C3")
        tops = [v for v in (*values, bound) if v is not None and np.isfinite(v)]
        if tops and max(tops) > 0:
            ax.set_ylim(top=1.1 * max(tops))
        ax.set_xlabel("passenger load [kg]")
        ax.set_ylabel(f"{label} [{unit}]")
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    finish_figure(fig, path, title)


def plot_regional(truth: dict, energies_mm2_s: dict[str, float], path: str | os.PathLike[str],
                  title: str = "") -> None:
    """The saturated loop's simulated energy gain against rail energy (worst over loads, one
    curve per probe), with the regional certificate's level and certified energies.

    Parameters
    ----------
    truth : dict
        :meth:`~elevdesign.certify.regional_truth.RegionalTruth.to_dict`.
    energies_mm2_s : dict of str to float
        Vertical markers: label -> rail energy, mm^2 s (certified energies, saturation onset).
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    fig, (ax, axc) = plt.subplots(1, 2, figsize=(12, 4.4))
    for p_idx, probe in enumerate(truth["probes"]):
        rows = [r for r in truth["rows"] if r["probe"] == p_idx]
        e = [r["energy_mm2_s"] for r in rows]
        g = [max((v for v in r["gain_mm_per_mm"] if v is not None), default=np.nan)
             for r in rows]
        short = probe.split(" (")[0]
        ax.semilogx(e, g, "o-", ms=4, color=f"C{p_idx}", label=short)
        axc.loglog(e, [r["peak_command_N"] for r in rows], "o-", ms=4, color=f"C{p_idx}",
                   label=short)
    ax.axhline(truth["level_mm_per_mm"], color="C3", lw=1.5,
               label=f"certified level {truth['level_mm_per_mm']:.4g}")
    axc.axhline(truth["force_limit_N"], color="C3", lw=1.5,
                label=f"force limit {truth['force_limit_N']:.0f} N")
    for k, (label, energy) in enumerate(energies_mm2_s.items()):
        for a in (ax, axc):
            a.axvline(energy, color="0.3", ls=("--", ":", "-.")[k % 3], lw=1.2,
                      label=f"{label} {energy:.3g} mm^2 s")
    ax.set_xlabel("rail energy integral |w|^2 dt [mm^2 s]")
    ax.set_ylabel("energy gain, worst over loads [mm/mm]")
    ax.set_ylim(bottom=0)
    axc.set_xlabel("rail energy integral |w|^2 dt [mm^2 s]")
    axc.set_ylabel("largest force command asked [N]")
    for a in (ax, axc):
        a.grid(True, alpha=0.3, which="both")
        a.legend(fontsize=7, loc="best")
    finish_figure(fig, path, title)


def plot_static_strokes(strokes_mm: dict[str, dict[str, float]], limit_mm: float,
                        path: str | os.PathLike[str], title: str = "") -> None:
    """Static stroke at every shoe and axis for each quasi-static case (its worst load),
    against the stroke limit.

    Parameters
    ----------
    strokes_mm : dict of str to dict of str to float
        Case label -> location (``"x1"``.. ``"y4"``) -> stroke, mm.
    limit_mm : float
        The stroke limit, mm (drawn at +/-).
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    cases = list(strokes_mm)
    locs = list(next(iter(strokes_mm.values()))) if cases else []
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(cases) + 3), 4.8))
    width = 0.8 / max(len(locs), 1)
    for j, loc in enumerate(locs):
        vals = [strokes_mm[c][loc] for c in cases]
        ax.bar(np.arange(len(cases)) + (j - (len(locs) - 1) / 2) * width, vals, width,
               label=f"shoe {loc[1:]}, {loc[0]}")
    for sign in (1, -1):
        ax.axhline(sign * limit_mm, color="r", ls="--", lw=1.0,
                   label="stroke limit" if sign > 0 else None)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(np.arange(len(cases)), cases, rotation=20, ha="right")
    ax.set_ylabel("static stroke [mm]")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(ncol=5, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22))
    finish_figure(fig, path, title)


def plot_pareto(stroke_limits_mm: Sequence[float], objectives: Sequence[float],
                stiffness_N_m: dict[str, Sequence[float]], path: str | os.PathLike[str],
                title: str = "") -> None:
    """Verified worst-case objective and the designed stiffness against the stroke limit.

    Parameters
    ----------
    stroke_limits_mm : sequence of float
        Stroke limits, mm.
    objectives : sequence of float
        Verified worst-case objective of the design at each limit.
    stiffness_N_m : dict of str to sequence of float
        Axis -> designed ke at each limit, N/m.
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(stroke_limits_mm, objectives, "o-")
    ax1.set_xlabel("stroke limit [mm]")
    ax1.set_ylabel("verified worst-case objective [-]")
    ax1.grid(True, alpha=0.3)
    for ax, ke in stiffness_N_m.items():
        ax2.plot(stroke_limits_mm, np.asarray(ke) / 1e3, "o-", label=f"ke_{ax}")
    ax2.set_xlabel("stroke limit [mm]")
    ax2.set_ylabel("designed shoe stiffness [kN/m]")
    ax2.grid(True, alpha=0.3)
    ax2.legend()
    finish_figure(fig, path, title)


def plot_distributions(values: dict[str, np.ndarray], threshold: float, xlabel: str,
                       path: str | os.PathLike[str], confidence: float = 0.95,
                       title: str = "") -> None:
    """Histogram and empirical CDF (with its DKW confidence band) of one figure per label,
    against a threshold.

    Parameters
    ----------
    values : dict of str to numpy.ndarray
        Label (e.g. ``"x"``) -> one value per sample, in the unit of ``xlabel``.
    threshold : float
        Drawn as a vertical line (e.g. the comfort threshold), same unit.
    xlabel : str
        Axis label with its unit.
    path : str or path-like
        File to write (atomically).
    confidence : float
        Level of the simultaneous CDF band ``sqrt(ln(2 / alpha) / (2 n))``.
    title : str
        Figure title.
    """
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.3))
    hi = max(float(np.max(v)) for v in values.values())
    bins = np.linspace(0.0, max(hi, threshold) * 1.05, 41)
    for label, v in values.items():
        v = np.sort(np.asarray(v, float))
        n = v.size
        ax1.hist(v, bins=bins, alpha=0.55, label=f"{label} (n = {n})")
        band = np.sqrt(np.log(2 / (1 - confidence)) / (2 * n))
        F = np.arange(1, n + 1) / n
        line, = ax2.step(v, F, where="post", label=label)
        ax2.fill_between(v, np.clip(F - band, 0, 1), np.clip(F + band, 0, 1), step="post",
                         color=line.get_color(), alpha=0.2, lw=0)
    unit = xlabel[xlabel.rfind("[") + 1:xlabel.rfind("]")] if "[" in xlabel else ""
    for ax in (ax1, ax2):
        ax.axvline(threshold, color="r", ls="--", lw=1.0, label=f"limit {threshold:g} {unit}")
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
    ax1.set_ylabel("samples [-]")
    ax2.set_ylabel(f"fraction of samples at or below [-] ({confidence:.0%} band)")
    ax2.set_ylim(0, 1.0)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8, loc="lower right")
    finish_figure(fig, path, title)


def plot_tornado(correlations: dict[str, dict[str, tuple[float, float, float]]],
                 path: str | os.PathLike[str], title: str = "") -> None:
    """Tornado chart: rank correlation of each factor with each figure, with intervals.

    Parameters
    ----------
    correlations : dict of str to dict of str to (float, float, float)
        Figure label -> factor -> (rho, low, high); factors drawn in the order given
        (largest first is the convention).
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    """
    factors: list[str] = []
    for table in correlations.values():
        factors += [f for f in table if f not in factors]
    n_fig = max(len(correlations), 1)
    fig, ax = plt.subplots(figsize=(8.5, 0.42 * len(factors) + 1.6))
    height = 0.8 / n_fig
    y = np.arange(len(factors))[::-1]
    for k, (label, table) in enumerate(correlations.items()):
        rho = np.array([table.get(f, (np.nan, np.nan, np.nan))[0] for f in factors])
        lo = np.array([table.get(f, (np.nan, np.nan, np.nan))[1] for f in factors])
        hi = np.array([table.get(f, (np.nan, np.nan, np.nan))[2] for f in factors])
        pos = y + (k - (n_fig - 1) / 2) * height
        ax.barh(pos, rho, height, label=label, alpha=0.8)
        # a percentile bootstrap of a few samples can leave its estimate outside the interval:
        # the bar shows the interval's reach on each side, never a negative length
        ax.errorbar(rho, pos, xerr=[np.maximum(rho - lo, 0), np.maximum(hi - rho, 0)],
                    fmt="none", ecolor="k", lw=0.8,
                    capsize=2)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_yticks(y, factors, fontsize=8)
    ax.set_xlim(-1, 1)
    ax.set_xlabel("Spearman rank correlation with the figure [-]")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    finish_figure(fig, path, title)


def plot_placement(curves: dict[float, dict[str, dict[str, tuple[Sequence[float],
                                                               Sequence[float]]]]],
                   bounds: dict[float, dict[str, dict[str, tuple[float, float]]]],
                   path: str | os.PathLike[str], title: str = "", protocol: str = "",
                   controller: str = "comfort MPC") -> None:
    """Ride A95 against the motors' force limit, one line per actuator placement, with
    each placement's comfort bound; one panel per load (rows) and floor axis (columns).

    Parameters
    ----------
    curves : dict
        ``curves[load_kg][axis][placement] = (force limits [N], mean A95 [mg])`` of the
        controller.
    bounds : dict
        ``bounds[load_kg][axis][placement] = (mean A95 [mg], peak force [N])`` of the comfort
        bound (no force limit; exact from its peak force on).
    path : str or path-like
        File to write (atomically).
    title : str
        Figure title.
    protocol : str
        The ride protocol, for the title.
    controller : str
        What the solid lines are, for the legend and the note.
    """
    loads = sorted(curves)
    axes_names = list(next(iter(curves.values())))
    fig, axes = plt.subplots(len(loads), len(axes_names), figsize=(6.2 * len(axes_names),
                                                                   3.6 * len(loads)),
                             sharex=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, load in enumerate(loads):
        for j, axis in enumerate(axes_names):
            ax = axes[i, j]
            for k, (name, (limits, a95)) in enumerate(curves[load][axis].items()):
                colour = colours[k % len(colours)]
                ax.plot(limits, a95, "o-", color=colour, label=f"{name}: {controller}")
                b_a95, b_peak = bounds[load][axis][name]
                ax.axhline(b_a95, color=colour, ls="--", lw=1)
                ax.plot([b_peak], [b_a95], "D", color=colour, ms=5, mfc="none")
            ax.set_title(f"{load:g} kg, floor {axis}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_ylim(bottom=0)
            if j == 0:
                ax.set_ylabel("Wd-weighted A95 p-p [mg]")
            if i == len(loads) - 1:
                ax.set_xlabel("force limit of every motor [N]")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    note = (f"solid: {controller} (mean over the realisations); dashed: the placement's comfort "
            "bound without a force limit, exact from its peak force (diamond) on")
    finish_figure(fig, path, f"{title}\n{note}" + (f" ({protocol})" if protocol else ""))
