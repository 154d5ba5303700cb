"""``elevdesign design``: the active path end to end, and the side process (the nominal
design, the grid and the tolerance bands in a spawned process) -- apart from
test_design_acceptance.py so that the two files run on different test workers."""

from __future__ import annotations

import json

import pytest

from elevdesign.cli import main

from .conftest import PAPER


def test_active_designs_and_sizing_run_end_to_end(tmp_path):
    # The active path (sequential gains, co-design, actuator sizing) on reduced settings:
    # two design loads, one start, three verification loads. Co-design starts from the
    # sequential optimum, so its verified worst case must not be worse (2 % smoothing slack).
    # (design.loads=2: both ends of the envelope, so the rated eccentric load is a design case;
    # with the empty car alone the sequential gains did not converge in 300 iterations)
    status = main(["design", str(PAPER), "--out", str(tmp_path), "--set", "design.loads=2",
                   "--set", "design.multistart=1", "--set", "design.grid_points=2",
                   "--set", "design.verification_loads=3",
                   "--set", "ride_evaluation.realisations=2"])
    spec = json.loads((tmp_path / "spec.json").read_text())
    assert status == 0 and spec["all_converged"]
    designs = spec["designs"]
    assert {"sequential_active", "codesign_active"} <= set(designs)
    co, seq = designs["codesign_active"], designs["sequential_active"]
    assert co["verified_worst_objective"] <= seq["verified_worst_objective"] * 1.02
    for run in spec["sizing"].values():
        for motor in run["motors"].values():
            assert motor["peak_force_N"] <= 300.0 + 1e-9
    assert "Actuator sizing" in (tmp_path / "SPEC.md").read_text()


def test_side_process_gives_the_same_report_as_one_process():
    # workers=2 runs the nominal design, the grid and the tolerance bands in a spawned
    # process; the report must be identical to running everything here, in order.
    from elevdesign import load_problem
    from elevdesign.design.job import run_design

    problem = load_problem(PAPER, ["design.loads=2", "design.multistart=1",
                                   "design.grid_points=2", "design.verification_loads=3",
                                   "ride_evaluation.realisations=2"])
    one = run_design(problem, include_active=False, workers=1)
    two = run_design(problem, include_active=False, workers=2)
    assert list(one.outcomes) == list(two.outcomes)
    for key in one.outcomes:
        assert one.outcomes[key].values == two.outcomes[key].values
        assert one.outcomes[key].worst.objective == two.outcomes[key].worst.objective
    assert one.grid_best_objective == two.grid_best_objective
    assert one.tolerance == two.tolerance


def test_a_failure_in_the_main_chain_stops_the_side_process(monkeypatch):
    # The side process is terminated, not waited for, when the job stops early.
    import time

    import elevdesign.design.job as job
    from elevdesign import load_problem

    def broken(*args, **kwargs):
        raise RuntimeError("stop here")

    monkeypatch.setattr(job, "optimize_design", broken)
    problem = load_problem(PAPER, ["design.verification_loads=3"])
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="stop here"):
        job.run_design(problem, include_active=False, workers=2)
    # the side job (nominal design + grid) alone takes ~30 s: it was not waited for
    assert time.perf_counter() - t0 < 20.0
    import multiprocessing

    assert multiprocessing.active_children() == []
