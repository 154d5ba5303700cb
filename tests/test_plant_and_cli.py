"""Plant export (python-control) and the command line end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import OUTPUT_NAMES, build_plant, modes_report
from elevdesign.cli import main
from elevdesign.errors import ModelError

from .conftest import PAPER


def test_control_export_has_names_and_matches_steady_state(paper):
    import control

    plant = build_plant(paper, 500.0, actuators=[("x", 1), ("y", 1)])
    sys = plant.to_control()
    assert isinstance(sys, control.StateSpace)
    assert list(sys.input_labels) == list(plant.input_names)
    assert list(sys.output_labels) == list(OUTPUT_NAMES)
    assert sys.state_labels[0] == "x_m"
    # python-control's DC gain vs our static solution: 1 mm at rail x1 moves the car in x
    u = np.zeros(len(plant.input_names))
    u[0] = 1e-3
    y_ss = plant.C @ plant.steady_state(u) + plant.D @ u
    dc = control.dcgain(sys) @ u
    np.testing.assert_allclose(dc, y_ss, atol=1e-15)
    assert dc[OUTPUT_NAMES.index("acc_floor_x_m_s2")] == pytest.approx(0.0, abs=1e-12)
    assert np.isfinite(control.poles(sys)).all()


def test_select_outputs_and_unknown_output(paper):
    plant = build_plant(paper, 0.0).select_outputs(["x_m", "tilt_rad"])
    assert plant.C.shape == (2, 26)
    with pytest.raises(ModelError, match="unknown output"):
        plant.output_index("z_m")


def test_modes_json_is_sorted_and_scriptable(capsys):
    assert main(["modes", str(PAPER), "--json", "--load", "800"]) == 0
    data = json.loads(capsys.readouterr().out)
    freqs = [m["frequency_hz"] for m in data["modes"]]
    assert freqs == sorted(freqs) and len(freqs) == 13
    assert {"frequency_hz", "damping_ratio", "dominant"} <= set(data["modes"][0])
    assert {m["dominant"] for m in data["modes"][:5]} == {"x", "y", "yaw", "pitch", "tilt"}


def test_modes_text(capsys, paper):
    assert main(["modes", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert "frequency [Hz]" in out and "yaw" in out
    report = modes_report(paper, 1600.0)
    assert report.load_kg == 1600.0


def test_load_outside_range_is_refused(capsys):
    assert main(["modes", str(PAPER), "--load", "-5"]) == 2
    assert "--load" in capsys.readouterr().err
    assert main(["modes", str(PAPER), "--load", "nan"]) == 2


def test_simulate_writes_csv_json_png(tmp_path, capsys):
    out = tmp_path / "run"
    status = main(["simulate", str(PAPER), "--scenario", "pulse_y", "--out", str(out),
                   "--set", "simulation.duration_s=5", "--load", "800"])
    assert status == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and "y_m" in header and "rail_y1_m" in header
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "pulse_y" and metrics["load_kg"] == 800.0
    assert metrics["signals"]["y_m"]["max_abs_m"] > 1e-3
    assert metrics["signals"]["x_m"]["max_abs_m"] == 0.0
    assert "a95_peak_to_peak_mg" in metrics["ride_quality"]["acc_floor_y_m_s2"]
    png = (out / "response.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    assert "max |y|" in capsys.readouterr().out


def test_simulate_unknown_scenario(tmp_path, capsys):
    status = main(["simulate", str(PAPER), "--scenario", "nope", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert status == 2 and "scenarios.nope" in err and "pulse_x" in err


def test_module_entry_point():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "elevdesign", "modes", str(PAPER), "--json"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["modes"]
