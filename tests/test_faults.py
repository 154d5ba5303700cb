"""Faults a new user meets: unexpected errors, interrupts, odd output folders, reruns.
Every case ends with one line and a defined exit status, and no half-written or mixed
output folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from elevdesign.cli import main

from .conftest import PAPER, process_group_ends

SHORT = ["--set", "simulation.duration_s=2"]


def _simulate(out, *extra):
    return main(["simulate", str(PAPER), "--scenario", "pulse_x", "--out", str(out), *SHORT,
                 *extra])


def test_unexpected_error_is_one_line_and_exit_3(monkeypatch, capsys):
    import elevdesign.studies.single_runs as runs

    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(runs, "modal_analysis", broken)
    assert main(["modes", str(PAPER)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "internal error in `modes`: ZeroDivisionError: boom" in err[0]
    assert "--debug" in err[0] and "Traceback" not in err[0]
    with pytest.raises(ZeroDivisionError):
        main(["modes", str(PAPER), "--debug"])
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "modes", str(PAPER)])


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "a_file", "is a file"),
    (lambda d: "", "empty"),
    (lambda d: d / "foreign", "not an elevdesign output"),
])
def test_bad_output_folder_is_refused_before_any_work(tmp_path, capsys, monkeypatch, make,
                                                      message):
    import elevdesign.studies.single_runs as runs

    (tmp_path / "a_file").write_text("keep me")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("keep me")
    started = []
    monkeypatch.setattr(runs, "simulate", lambda *a, **k: started.append(1))
    assert _simulate(make(tmp_path)) == 2
    assert message in capsys.readouterr().err
    assert not started                                   # refused before any computation
    assert (tmp_path / "a_file").read_text() == "keep me"
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "keep me"


def test_unwritable_parent_is_refused(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root can write anywhere")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert _simulate(locked / "out") == 2
        assert "not a writable folder" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_output_folder_has_a_manifest_and_a_rerun_replaces_it_whole(tmp_path):
    out = tmp_path / "run"
    assert _simulate(out) == 0
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["command"][:2] == ["elevdesign", "simulate"]
    assert len(manifest["problem_sha256"]) == 64
    assert manifest["overrides"] == ["simulation.duration_s=2"]
    assert sorted(manifest["files"]) == sorted(p.name for p in out.iterdir()
                                               if p.name != "run.json")
    assert manifest["elevdesign_version"] and manifest["finished_utc"] >= manifest["started_utc"]
    (out / "stale.png").write_bytes(b"from an earlier run")
    assert _simulate(out) == 0
    assert not (out / "stale.png").exists()                # no stale file beside new ones
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left


def test_a_failure_while_writing_leaves_the_previous_folder_as_it_was(tmp_path, monkeypatch):
    import elevdesign.report.scenario as scenario

    out = tmp_path / "run"
    assert _simulate(out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def half_written(run, out_dir, columns=None):
        (out_dir / "timeseries.csv").write_text("half")
        raise OSError("disk full")

    monkeypatch.setattr(scenario, "write_scenario_run", half_written)
    import elevdesign.cli as cli  # the CLI imports the writer when the command runs

    assert cli.main(["simulate", str(PAPER), "--scenario", "pulse_x", "--out", str(out),
                     *SHORT]) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_a_command_at_once_with_one_line(tmp_path, sig, status):
    # A long reproduce (20+ s) stopped after it has started: within 2 s, one line, 128 +
    # signal, and the output folder never appears.
    out = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "elevdesign", "reproduce", str(PAPER),
                             "--out", str(out)], stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)
    assert proc.poll() is None
    t0 = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - t0 < 2.0
    assert proc.returncode == status
    assert err.strip().splitlines()[-1].startswith("elevdesign: stopped by")
    assert "Traceback" not in err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_ctrl_c_stops_the_optimiser_and_its_side_process(tmp_path):
    # Ctrl-C reaches the whole process group (the design's side process too) while IPOPT
    # runs: the optimiser stops (no swallowed signal, no "converged" SPEC.md), one line,
    # exit 130, no process left, no output folder.
    out = tmp_path / "d"
    proc = subprocess.Popen([sys.executable, "-m", "elevdesign", "design", str(PAPER), "--out",
                             str(out)], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    time.sleep(10.0)                                   # inside the robust passive IPOPT
    assert proc.poll() is None
    t0 = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - t0 < 2.5
    assert proc.returncode == 130
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("elevdesign: stopped")
    assert "WARNING" not in err                        # CasADi's interrupt notice is not passed on
    assert not out.exists()
    # the group is gone (multiprocessing's resource tracker ends last)
    assert process_group_ends(proc.pid, 3.0), "a process of the design outlived it"


def _problem_file(tmp_path, transform):
    text = PAPER.read_text()
    path = tmp_path / "p.toml"
    path.write_text(transform(text))
    return path


@pytest.mark.parametrize("transform, field", [
    (lambda t: t.replace("mass_kg = ", "mass_kg = " + "9" * 400 + " #", 1), "car.mass_kg"),
    (lambda t: t.replace("mass_kg = ", "mass_kg = " + "9" * 4400 + " #", 1), "(TOML syntax)"),
    (lambda t: t + "\n[" + ".".join(["x"] * 3000) + "]\nv = 1\n", "(TOML structure)"),
    (lambda t: t + "\nzz = " + "[" * 5000 + "]" * 5000 + "\n", "(TOML structure)"),
])
def test_oversized_or_overnested_files_are_refused(tmp_path, capsys, transform, field):
    assert main(["modes", str(_problem_file(tmp_path, transform))]) == 2
    err = capsys.readouterr().err
    assert f"field '{field}'" in err and "Traceback" not in err


@pytest.mark.parametrize("sets, expect", [
    (["car.mass_kg=1e-300"], "car.mass_kg"),
    (["car.Jz_kg_m2=5e-324"], "car.Jz_kg_m2"),
    (["shoes.roller_mass_kg=1e-4"], "shoes.roller_mass_kg"),
    (["car.mass_kg=" + "9" * 4400], "car.mass_kg"),
    (["shoes.roller_mass_kg=0.01", "shoes.cr_x=1e7"], "time constant"),     # stiff roller
    (["simulation.duration_s=2", "simulation.dt_s=1e-7", "--outputs=x_m"], "GiB"),  # 12 GiB
    (["scenarios.pulse_x.start_s=0", "simulation.duration_s=3600"], "--outputs"),  # 3 GB CSV
])
def test_physically_meaningless_or_oversized_runs_are_refused_before_work(tmp_path, capsys, sets,
                                                                          expect):
    argv = ["simulate", str(PAPER), "--scenario", "pulse_x", "--out", str(tmp_path / "never")]
    if sets[-1].startswith("--"):
        argv.append(sets.pop())
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "never").exists()


def test_a_ride_whose_profile_would_not_fit_in_memory_is_refused(tmp_path, capsys):
    argv = ["simulate", str(PAPER), "--scenario", "ride_10", "--out", str(tmp_path / "never"),
            "--set", "scenarios.ride_10.min_wavelength_m=1e-6",
            "--set", "scenarios.ride_10.max_wavelength_m=1e4"]
    assert main(argv) == 2
    assert "min_wavelength_m" in capsys.readouterr().err


def test_stiff_but_resolvable_roller_gives_the_converged_peak():
    # Up to |lambda| dt = 1e5 the exact discretisation holds the pulse peak: a 10 g roller on
    # a 1e5 N s/m tyre against a 1 kg one (both far stiffer than the shoe): within 0.1 %.
    import numpy as np

    from elevdesign import load_problem
    from elevdesign.model.plant import build_plant
    from elevdesign.sim.excitation import excitation_for
    from elevdesign.sim.simulator import simulate

    peaks = []
    for mass in (1.0, 0.01):
        p = load_problem(PAPER, [f"shoes.roller_mass_kg={mass}", "shoes.cr_x=1e5",
                                 "simulation.duration_s=4"])
        r = simulate(build_plant(p, 0.0), excitation_for(p, "pulse_x"))
        peaks.append(np.abs(r.signal("x_m")).max())
    assert peaks[1] == pytest.approx(peaks[0], rel=1e-3)


def test_simulate_outputs_choose_the_csv_columns(tmp_path):
    out = tmp_path / "s"
    assert _simulate(out, "--outputs", "x_m,delta_x1_m") == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert header == "time_s,x_m,delta_x1_m"
    assert _simulate(tmp_path / "t", "--outputs", "x_m,bogus") == 2


def test_non_finite_result_names_the_first_signal_and_time():
    import numpy as np

    from elevdesign.errors import ModelError
    from elevdesign.sim.results import SimulationResult, check_finite

    out = np.zeros((1, 2, 5, 3))
    out[0, 1, 3, 2] = np.nan
    out[0, 0, 4, 1] = np.inf
    r = SimulationResult(time_s=np.arange(5) * 0.01, outputs=out, inputs=np.zeros((1, 2, 5, 1)),
                         states=None, output_names=("a_m", "b_m", "c_m"), input_names=("u",),
                         state_names=(), case_labels=("load=0kg",), scenario_names=("s0", "s1"))
    with pytest.raises(ModelError, match=r"c_m is nan at t = 0\.03 s .*scenario s1"):
        check_finite(r)


def test_every_allowed_hint_is_true_to_its_field():
    # The hint of every field of every spec names what the field takes: no text field,
    # list or choice is ever described as "any finite number".
    import dataclasses
    import types
    import typing

    from elevdesign.problem.schema import allowed_hint
    from elevdesign.problem.specs import SCENARIO_KINDS, Problem

    seen, todo = set(), [Problem, *SCENARIO_KINDS.values()]
    checked = 0
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.add(cls)
        hints = typing.get_type_hints(cls)
        for fld in dataclasses.fields(cls):
            tp = hints[fld.name]
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 1:
                tp = args[0]
            if dataclasses.is_dataclass(tp):
                todo.append(tp)
                continue
            if not fld.metadata:
                continue
            hint = allowed_hint(tp, fld.metadata)
            checked += 1
            numeric = tp in (int, float) and not fld.metadata.get("choices")
            assert ("finite number" in hint) <= numeric, (cls.__name__, fld.name, hint)
            for choice in fld.metadata.get("choices") or fld.metadata.get("item_choices") or ():
                assert str(choice) in hint
    assert checked > 150


@pytest.mark.parametrize("transform, expect", [
    (lambda t: t.replace('shape = "rectangular"\n', "", 1), "one of rectangular, half_sine"),
    (lambda t: t.replace("shoes = [1]", 'shoes = [1, "a"]', 1), "(1, 2, 3, 4)"),
])
def test_messages_give_the_true_allowed_values(tmp_path, capsys, transform, expect):
    assert main(["modes", str(_problem_file(tmp_path, transform))]) == 2
    assert expect in capsys.readouterr().err


def _own_car(text):
    """The paper's file as a user's own: other scenario names, no step, no [compare]."""
    text = text.replace("[scenarios.pulse_xy]", "[scenarios.bump]")
    text = text.replace("[scenarios.ride_10]", "[scenarios.run]")
    start = text.index("[scenarios.step_xy]")
    end = text.index("[scenarios.", start + 5)
    text = text[:start] + text[end:]
    start = text.index("[compare]")
    end = text.index("\n[", start + 5) if "\n[" in text[start + 5:] else len(text)
    return text[:start] + text[end:]


def test_own_car_design_picks_scenarios_by_kind(tmp_path):
    from elevdesign import load_problem
    from elevdesign.problem.loader import check_design_scenarios

    problem = load_problem(_problem_file(tmp_path, _own_car))
    # the paper's names are absent: the first pulse and ride of the file; no step needed
    assert problem.design.pulse_scenario == "pulse_x"
    assert problem.design.ride_scenario == "run"
    check_design_scenarios(problem)


def test_own_car_compare_picks_cases_by_role_and_reproduce_lists_what_it_lacks(tmp_path,
                                                                              capsys):
    from elevdesign import load_problem
    from elevdesign.problem.loader import check_compare

    path = _problem_file(tmp_path, _own_car)
    problem = load_problem(path)
    # first pulse, a pulse at another shoe (the far shoe), no step in this file, first ride
    assert problem.compare.scenarios == ("pulse_x", "pulse_xy_shoe4", "run")
    check_compare(problem)
    assert main(["reproduce", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "pulse_xy (pulse), step_xy (step), ride_10 (ride)" in err
    assert not (tmp_path / "r").exists()


def test_own_car_lists_every_wrong_design_scenario_at_once(tmp_path, capsys):
    path = _problem_file(tmp_path, _own_car)
    argv = ["design", str(path), "--out", str(tmp_path / "d"), "--set",
            "design.pulse_scenario=nope", "--set", "design.ride_scenario=bump",
            "--set", "design.weights.step_peak=1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    for text in ("design.pulse_scenario = 'nope'", "design.ride_scenario = 'bump'",
                 "design.step_scenario = 'step_xy'", "its ride scenarios: run, ride_6, ride_18",
                 "none; add a [scenarios.NAME] with kind = 'step'"):
        assert text in err


def test_qpoases_prints_no_banner():
    # qpOASES prints its copyright notice from C++ when CasADi makes its first memory, before
    # printLevel "none" applies; the MPC makes that memory silenced. Checked at the file
    # descriptor (a subprocess), with the result unchanged by the silencing.
    code = ("from elevdesign import load_problem, build_plant\n"
            "from elevdesign.control.factory import mpc_controller, actuator_model\n"
            "from elevdesign.sim.closed_loop import simulate_closed_loop\n"
            "from elevdesign.sim.excitation import excitation_for\n"
            f"p = load_problem({str(PAPER)!r}, ['simulation.duration_s=2', "
            "'control.mpc.solver=qpoases'])\n"
            "pl = build_plant(p, 0.0, actuators=p.actuator.locations)\n"
            "print('before', flush=True)\n"
            "c = mpc_controller(p, pl, estimator='full_state')\n"
            "r = simulate_closed_loop(pl, excitation_for(p, 'pulse_xy'), c, "
            "actuator=actuator_model(p))\n"
            "print('peak', float(abs(r.signal('x_m')).max()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert "qpOASES" not in out and out.startswith("before\n")
    assert float(out.split("peak")[1]) == pytest.approx(1.4743e-3, rel=1e-3)


def test_stop_notice_filter_passes_everything_else_on(capfd):
    from elevdesign.native_output import stop_notices_filtered

    for stopped in (False, True):
        with stop_notices_filtered(lambda s=stopped: s):
            os.write(2, b"IPOPT says something\n")
            os.write(2, b'CasADi WARNING("KeyboardInterruptException") [ipopt_nlp.cpp:95]\n')
        err = capfd.readouterr().err
        assert "IPOPT says something" in err
        assert ("KeyboardInterruptException" in err) is (not stopped)
