"""Effort metrics against closed forms; ``elevdesign reproduce`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import SimulationResult
from elevdesign.analysis.effort import effort_metrics
from elevdesign.cli import main
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.studies.paper_reference import PAPER_TABLE2

from .browser import check_report_page, table_row
from .conftest import PAPER


def _result(columns: dict[str, np.ndarray], t: np.ndarray) -> SimulationResult:
    names = tuple(columns)
    out = np.stack([columns[n] for n in names], axis=-1)[None, None]
    return SimulationResult(time_s=t, outputs=out, inputs=np.zeros((1, 1, t.size, 0)),
                            states=None, output_names=names, input_names=(), state_names=(),
                            case_labels=("c",), scenario_names=("s",))


def test_effort_of_known_force_and_motion():
    # f = F sin(w t), delta' = V sin(w t): P = F V sin^2 >= 0, energy in = F V T / 2 over
    # whole periods, nothing out; rms force F / sqrt 2; saturation where |command| > limit.
    t = np.linspace(0, 10, 100001)
    w = 2 * np.pi
    F, V = 200.0, 0.01
    cols = {"motor_force_x1_N": F * np.sin(w * t), "command_x1_N": 1.5 * F * np.sin(w * t),
            "delta_rate_x1_m_s": V * np.sin(w * t), "delta_x1_m": 0.004 * np.cos(w * t),
            "delta_x4_m": 0.012 * np.sin(w * t)}
    e = effort_metrics(_result(cols, t), force_limit_N=F, stroke_limit_m=0.01)
    m = e.motors["x1"]
    assert m.peak_force_N == pytest.approx(F)
    assert m.rms_force_N == pytest.approx(F / np.sqrt(2), rel=1e-6)
    assert m.energy_in_J == pytest.approx(F * V * 10 / 2, rel=1e-6)
    assert m.energy_out_J == pytest.approx(0.0, abs=1e-12)
    assert m.peak_power_W == pytest.approx(F * V, rel=1e-6)
    # |1.5 F sin| > F for a fraction 1 - (2/pi) asin(1/1.5) of the time
    frac = 1 - 2 / np.pi * np.arcsin(1 / 1.5)
    assert m.time_in_saturation_s == pytest.approx(10 * frac, rel=1e-3)
    assert e.peak_stroke_m == {"x1": pytest.approx(0.004), "x4": pytest.approx(0.012)}
    assert e.stroke_exceeded
    # a motor that only brakes (P = -F V sin^2) puts nothing in
    cols["delta_rate_x1_m_s"] = -cols["delta_rate_x1_m_s"]
    m = effort_metrics(_result(cols, t), F, 0.02).motors["x1"]
    assert m.energy_in_J == pytest.approx(0.0, abs=1e-12)
    assert m.energy_out_J == pytest.approx(F * V * 10 / 2, rel=1e-6)


def test_bundled_problem_is_the_repository_copy():
    assert bundled_problem_path().read_text(encoding="utf-8") == PAPER.read_text(encoding="utf-8")


def test_result_to_json_and_csv(tmp_path):
    t = np.linspace(0, 1, 11)
    r = _result({"x_m": t ** 2}, t)
    r.to_json(tmp_path / "r.json")
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["runs"][0]["columns"]["x_m"][-1] == 1.0
    r.to_csv(tmp_path / "r.csv")
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "time_s,x_m" and len(lines) == 12


def test_reproduce_end_to_end(tmp_path, capsys):
    # The whole study from the bundled problem file (shortened to 12 s to keep the suite
    # fast; the full 30 s run is the benchmark). Every output file appears; REPORT.md
    # carries the paper's Table 2 beside ours, the far-shoe and ride comparisons, and a
    # verdict on every sweep statement.
    out = tmp_path / "repro"
    assert main(["reproduce", "--out", str(out), "--set", "simulation.duration_s=12",
                 "--set", "ride_evaluation.realisations=2"]) == 0
    stdout = capsys.readouterr().out
    assert "Table 2 on our model" in stdout
    names = {p.name for p in out.iterdir()}
    assert {"REPORT.md", "report.json", "fig04_pulse_x.png", "fig07_passive_stiffness.png",
            "fig12_active_damping.png", "fig13_far_shoe.png"} <= names
    for name in names:
        if name.endswith(".png"):
            assert (out / name).read_bytes()[:4] == b"\x89PNG"
    text = (out / "REPORT.md").read_text()
    for q, row in PAPER_TABLE2.items():
        assert f"{row[0]:.4f} / {row[1]:.4f}" in text, q      # the paper's numbers, verbatim
    assert "pulse_xy_shoe4 | pd" in text and "ride_10 | skyhook" in text
    data = json.loads((out / "report.json").read_text())
    assert len(data["trends"]) >= 10
    for trend in data["trends"]:
        assert trend["statement"] in text
    # a statement of the paper that our model does reproduce (it can fail: the check is
    # computed from the sweep)
    acc = [t for t in data["trends"] if t["statement"].startswith("x acceleration increases")]
    assert acc and acc[0]["agrees"]
    # the paper's Table 2 claim holds on its ideal sensors (shown beside, labelled); on the
    # car's real sensors (the default) the PD reads the filter's estimate and does less
    ideal = {q["quantity"]: q for q in data["table2_ideal"]["quantities"]}
    assert ideal["x"]["iae_change_pct"] < -50 and ideal["y"]["iae_change_pct"] < -50
    real = {q["quantity"]: q for q in data["table2"]["quantities"]}
    assert ideal["x"]["iae_change_pct"] < real["x"]["iae_change_pct"] < 0
    assert "The same with ideal sensors" in text and "**Sensing**" in text
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    # the page: every figure drawn (the time traces and the sweeps interactive), Table 2's
    # numbers as report.json has them
    reading = check_report_page(out, expect_live={"fig04_pulse_x.png", "fig13_far_shoe.png",
                                                  "fig07_passive_stiffness.png",
                                                  "fig14_ride_floor_acceleration.png"})
    q = real["x"]
    row = table_row(reading, "x [m; IAE m s]")
    assert row[4] == f"{q['passive_max']:.4f} / {q['passive_iae']:.4f}"
    assert row[5] == f"{q['active_max']:.4f} / {q['active_iae']:.4f}"
