"""Every figure elevdesign writes. Matplotlib with the non-interactive Agg backend.

Quantities are SI inside; figures show convenient scales (mm, mrad, m/s^2) and
say the unit on every axis.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .atomic_io import write_bytes_atomic
from .modal import Mode
from .results import SimulationResult

__all__ = ["Trace", "plot_six_panel", "plot_modes", "save_figure"]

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


def save_figure(fig: plt.Figure, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """Render ``fig`` to PNG and write it atomically; the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


def plot_six_panel(traces: Sequence[Trace], path: str | os.PathLike[str],
                   title: str = "") -> None:
    """The paper's Fig. 4 layout: excitation, yaw, tilt, pitch, x, y against time.

    The excitation panel draws every rail input that is not zero throughout
    (of the first trace).
    """
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    first = traces[0]
    for ax, (key, panel_title, ylabel, scale) in zip(axes.ravel(), _PANELS, strict=True):
        if key == "excitation":
            drawn = False
            for name in first.result.input_names:
                if not name.startswith("rail_"):
                    continue
                series = first.result.signal(name, first.case, first.scenario)
                if np.any(series != 0):
                    ax.plot(first.result.time_s, series * scale,
                            label=name.removeprefix("rail_").removesuffix("_m"))
                    drawn = True
            if drawn:
                ax.legend(fontsize=8, loc="upper right", ncol=2)
        else:
            for tr in traces:
                ax.plot(tr.result.time_s, tr.result.signal(key, tr.case, tr.scenario) * scale,
                        label=tr.label, lw=1.0)
            if len(traces) > 1:
                ax.legend(fontsize=8, loc="upper right")
        ax.set_title(panel_title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_modes(modes: Sequence[Mode], path: str | os.PathLike[str], title: str = "") -> None:
    """Natural frequency against damping ratio, one labelled marker per mode."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in modes:
        ax.plot(m.frequency_hz, m.damping_ratio * 100, "o", color="C0")
        ax.annotate(m.dominant, (m.frequency_hz, m.damping_ratio * 100), fontsize=7,
                    textcoords="offset points", xytext=(4, 2))
    ax.set_xscale("log")
    ax.set_xlabel("natural frequency [Hz]")
    ax.set_ylabel("damping ratio [%]")
    ax.grid(True, which="both", alpha=0.3)
    if title:
        ax.set_title(title)
    save_figure(fig, path)
