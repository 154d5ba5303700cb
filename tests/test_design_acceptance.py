"""``elevdesign design`` end to end on the paper problem, and its acceptance checks.

One run (reduced settings: 2 design loads, 1 start, a 3-point grid; still 21 verification
loads over the full envelope and the full 30 s pulse) serves every check, to keep the
suite fast. The full-settings run is ``benchmarks/bench_design.py``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign.cli import main

from .browser import check_report_page, table_row
from .conftest import PAPER

REDUCED = ["--set", "design.loads=2", "--set", "design.multistart=1",
           "--set", "design.grid_points=3", "--set", "design.verification_loads=21",
           "--set", "ride_evaluation.realisations=2"]


@pytest.fixture(scope="module")
def design_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    status = main(["design", str(PAPER), "--out", str(out), "--passive-only", *REDUCED])
    return status, out, json.loads((out / "spec.json").read_text())


def test_design_report_page_renders_in_chromium_with_the_specs_numbers(design_run):
    _, out, spec = design_run
    reading = check_report_page(out, expect_live={"objective_vs_load.png"})
    rob = spec["designs"]["robust_passive"]["values"]
    for name, unit in (("ke_x", "N/m"), ("ke_y", "N/m"), ("ce_x", "N s/m"), ("ce_y", "N s/m")):
        assert table_row(reading, f"{name} [{unit}]")[1] == f"{rob[name]:.4g}"
    assert "report.html" in json.loads((out / "run.json").read_text())["files"]


def test_design_writes_spec_and_succeeds(design_run):
    status, out, spec = design_run
    assert status == 0 and spec["all_converged"]
    assert (out / "objective_vs_load.png").read_bytes()[:4] == b"\x89PNG"
    text = (out / "SPEC.md").read_text()
    for heading in ("Recommended passive shoe", "Designs compared", "Per-load verification",
                    "Modes of the recommended passive shoe", "Solver",
                    "Ride on the evaluation protocol (ride_10, 2 rail realisations x 30 s)"):
        assert heading in text
    rob = spec["designs"]["robust_passive"]
    assert rob["optimization"]["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert len(rob["verification"]) == 21
    assert set(spec["tolerance_band"]) == {"ke_x", "ke_y", "ce_x", "ce_y"}
    assert {"empty", "full"} == set(spec["modes"])


def test_design_rides_are_the_protocol_runs_compare_makes(design_run):
    # One evaluation protocol: the design job's ride figures for its baseline are what the
    # ride protocol gives the passive car (compare's passive rows) at the same loads, and
    # the recommended shoe's are what the protocol gives a car built with its ke/ce.
    from elevdesign import build_plant, load_problem
    from elevdesign.control.factory import actuator_model, passive_controller
    from elevdesign.design.model import VARIABLES
    from elevdesign.design.verify import design_shoe_parameters
    from elevdesign.studies.ride_protocol import run_rides

    _, out, spec = design_run
    problem = load_problem(PAPER, ["ride_evaluation.realisations=2"])
    ride = spec["ride_protocol"]
    assert ride["full_length"] and ride["protocol"] == "2 rail realisations x 30 s"
    act = actuator_model(problem)
    for label in ("baseline", "robust_passive"):
        values = spec["designs"][label]["values"]
        shoes = design_shoe_parameters(np.array([values[v] for v in VARIABLES]))
        loads = [s["load_kg"] for s in ride["designs"][label]]
        assert loads == [0.0, 800.0, 1600.0]
        plants = [build_plant(problem, m, actuators=act.locations, **shoes) for m in loads]
        _, stats = run_rides(problem, passive_controller(problem), "ride_10", label=label,
                             loads_kg=loads, plants=plants)
        for mine, theirs in zip(ride["designs"][label], stats, strict=True):
            assert mine["a95_x_mg"] == list(theirs.a95_x_mg)
            assert mine["max_pp_y_mg"] == list(theirs.max_pp_y_mg)
    text = (out / "SPEC.md").read_text()
    base0 = ride["designs"]["baseline"][0]["a95_x_mg_spread"]["mean"]
    assert f"| baseline (problem file) | 0 | {base0:.2f} (" in text


def test_robust_passive_beats_paper_and_grid(design_run):
    # Acceptance: the verified worst case (21 loads, exact metrics) of the optimised passive
    # design is no worse than the paper's ke/ce and no worse than the grid search's best.
    _, _, spec = design_run
    rob = spec["designs"]["robust_passive"]["verified_worst_objective"]
    base = spec["designs"]["baseline"]["verified_worst_objective"]
    grid = spec["grid_search"]["best_worst_objective"]
    assert rob <= base
    assert rob <= grid * (1 + 1e-9)


def test_robust_versus_nominal(design_run):
    # Acceptance: robust and nominal designs differ, or SPEC.md shows with numbers why not.
    # With the static cases the empty-car design fails at the rated (eccentric) load.
    _, out, spec = design_run
    rob = spec["designs"]["robust_passive"]
    nom = spec["designs"]["nominal_passive"]
    text = (out / "SPEC.md").read_text()
    nom_bad = [e for e in nom["verification"] if not e["feasible"]]
    if nom_bad:
        assert "they differ" in text and all(e["feasible"] for e in rob["verification"])
    elif rob["verified_worst_objective"] < nom["verified_worst_objective"] * (1 - 1e-3):
        assert "better than the empty-car design" in text
    else:
        assert "coincide" in text
        assert rob["verified_worst_load_kg"] == nom["verified_worst_load_kg"]


def test_recommended_shoe_keeps_every_static_case_in_the_stroke_budget(design_run):
    # Acceptance (design physics): recomputed here from the raw pieces -- each static case's
    # equilibrium and the exact 1 ms pulse simulation at the same shoe and load -- the
    # recommended shoe keeps static + dynamic stroke within the limit at all 21 loads.
    from elevdesign import build_plants, car_parameters, excitation_for, load_problem, simulate
    from elevdesign.analysis.static import static_response

    _, out, spec = design_run
    problem = load_problem(PAPER)
    values = spec["designs"]["robust_passive"]["values"]
    shoe = {f"{k}_{ax}{i}_{'N_m' if k == 'ke' else 'N_s_m'}": values[f"{k}_{ax}"]
            for k in ("ke", "ce") for ax in "xy" for i in range(1, 5)}
    loads = spec["verification_loads_kg"]
    assert len(loads) == 21
    plants = build_plants([car_parameters(problem, m, **shoe) for m in loads], load_kg=loads)
    res = simulate(plants, excitation_for(problem, "pulse_xy"))
    limit = problem.actuator.stroke_limit_m
    cases = ["sill_loading", "rail_misalignment", "side_force_10"]
    for c, load in enumerate(loads):
        for ax in "xy":
            for i in range(1, 5):
                delta = res.signal(f"delta_{ax}{i}_m", c, 0)
                dyn = np.abs(delta).max()
                roller = res.signal(f"car_{ax}{i}_m", c, 0) - delta     # roller position
                kr = problem.shoes.value(f"kr_{ax}", i)
                dyn_force = kr * np.abs(roller - res.signal(f"rail_{ax}{i}_m", c, 0)).max()
                for case in cases + (["eccentric_pp", "eccentric_mm", "eccentric_pm",
                                      "eccentric_mp"] if load == loads[-1] else []):
                    r = static_response(problem, case, 1600.0 if case.startswith("ecc")
                                        else load, **shoe)
                    st = r.stroke_m[f"{ax}{i}"]
                    assert abs(st) + dyn <= limit * (1 + 1e-6), (case, load, ax, i)
                    # no lift-off: static shoe force + dynamic roller force within the preload
                    assert abs(r.shoe_force_N[f"{ax}{i}"]) + dyn_force <= \
                        problem.shoes.roller_preload_N, (case, load, ax, i)
    # no variable on a bound without a named physical limit
    for flag in spec["why"]["robust_passive"]["bounds"]:
        assert flag["reason"], flag
    text = (out / "SPEC.md").read_text()
    assert "Why the answer is what it is" in text and "Static load cases" in text
    assert "WARNING" not in text


def test_design_solver_failure_exits_nonzero(tmp_path, capsys):
    # IPOPT stopped after 2 iterations: reported, best verified point written, exit 1.
    status = main(["design", str(PAPER), "--out", str(tmp_path), "--passive-only", *REDUCED,
                   "--set", "design.max_iterations=2", "--set", "design.grid_points=2",
                   "--set", "design.verification_loads=3"])
    assert status == 1
    assert "did not converge" in capsys.readouterr().err
    text = (tmp_path / "SPEC.md").read_text()
    assert "NOT CONVERGED" in text and "Maximum_Iterations_Exceeded" in text
    assert json.loads((tmp_path / "spec.json").read_text())["all_converged"] is False


def test_natural_frequency_floor_holds_over_the_envelope():
    # With `design.lowest_frequency_min_hz` the optimiser keeps every mode above the floor
    # (eigenvalue constraints with exact derivatives); the exact verification at 21 loads
    # confirms it, and the floor binds (the unconstrained optimum, stiffened by the stroke
    # budget of the static cases, has a 1.03 Hz mode).
    from elevdesign import load_problem
    from elevdesign.design.job import PASSIVE
    from elevdesign.design.optimize import optimize_design
    from elevdesign.design.verify import evaluate_design

    problem = load_problem(PAPER, ["design.lowest_frequency_min_hz=1.08", "design.loads=2"])
    res = optimize_design(problem, PASSIVE, False, multistart=1)
    assert res.success
    refs = {"ride_acc_x": 1.0, "ride_acc_y": 1.0, "pulse_peak_x": 1.0, "pulse_peak_y": 1.0,
            "pulse_iae_x": 1.0, "pulse_iae_y": 1.0}
    evals = evaluate_design(problem, res.vector(), problem.load.envelope(21), False, refs)
    lowest = min(e.lowest_frequency_hz for e in evals)
    assert 1.08 * (1 - 1e-6) <= lowest < 1.12
