"""Monte Carlo studies: the fast paired simulators against the exact ones, determinism
(workers, chunking, resume after a kill), Dask (LocalCluster, a killed worker, a real
scheduler with two workers), the statistics' coverage, the physics of the population."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from elevdesign import build_plants, car_parameters, load_problem
from elevdesign.cli import main
from elevdesign.montecarlo.population import DRAW_COLUMNS, draw_samples, population
from elevdesign.montecarlo.runner import run_montecarlo
from elevdesign.montecarlo.statistics import (
    bootstrap_percentile,
    ecdf_band,
    mean_interval,
    spearman_interval,
    wilson_interval,
)
from elevdesign.montecarlo.store import StudyMismatchError
from elevdesign.sim.excitation import ride_realisations

from .browser import check_report_page, table_row
from .conftest import PAPER, process_group_ends

#: a small, fast study: 6 s rides (every sample still a full, exact ride of that length)
SMALL = ["montecarlo.duration_s=6", "montecarlo.chunk_size=3", "montecarlo.bootstrap_resamples=200"]


def _sets(overrides) -> list[str]:
    """``--set`` arguments for the command line."""
    return [arg for o in overrides for arg in ("--set", o)]


def _problem(*extra: str):
    return load_problem(PAPER, [*SMALL, *extra])


def _assert_same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=0, err_msg=k)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Eight samples in this process, chunks of 3 (the reference every other run matches)."""
    return run_montecarlo(_problem(), tmp_path_factory.mktemp("ref") / "s", samples=8,
                          workers=0).columns


# ---- the fast simulators ------------------------------------------------------------------

def _rides(problem, n):
    return ride_realisations(problem, "ride_10", range(100, 100 + n))


def test_paired_ride_simulator_equals_the_exact_simulator(paper):
    # the streaming modal simulator of Monte Carlo vs simulate() (same discretisation,
    # different arithmetic order): 1e-9 relative to each signal's peak (measured ~1e-14)
    from elevdesign.sim.paired import paired_runs
    from elevdesign.sim.simulator import simulate

    problem = load_problem(PAPER, ["simulation.duration_s=8"])
    loads = [0.0, 700.0, 1600.0]
    plants = build_plants([car_parameters(problem, m) for m in loads], load_kg=loads)
    excs = _rides(problem, 3)
    for r, y in paired_runs(plants, excs):
        ref = simulate(plants[r], excs[r], store_states=False).outputs[0, 0]
        scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
        assert np.max(np.abs(y - ref) / scale) < 1e-9


@pytest.mark.parametrize("delay_s", [0.0, 0.002])
def test_paired_closed_loop_equals_the_exact_closed_loop(paper, delay_s):
    # PD + compensation (compiled static-gain loop) and sky-hook, with the 300 N limit, the
    # 2 ms lag and a measurement delay, vs simulate_closed_loop: 1e-9 relative
    from elevdesign.control.factory import actuator_model, pd_controller, skyhook_controller
    from elevdesign.model.sensors import SensorModel
    from elevdesign.sim.closed_loop import simulate_closed_loop
    from elevdesign.sim.paired_closed_loop import closed_loop_paired_runs

    problem = load_problem(PAPER, ["simulation.duration_s=6"])
    loads = [0.0, 1600.0]
    plants = build_plants([car_parameters(problem, m) for m in loads],
                          actuators=problem.actuator.locations, load_kg=loads)
    excs = _rides(problem, 2)
    outs = ["acc_floor_x_m_s2", "delta_x1_m", "delta_y1_m", "motor_force_x1_N"]
    sensors = SensorModel(delay_s=delay_s)
    for ctrl in (pd_controller(problem), skyhook_controller(problem)):
        act = actuator_model(problem)
        for r, y in closed_loop_paired_runs(plants, excs, ctrl, actuator=act, sensors=sensors,
                                            outputs=outs):
            ref = simulate_closed_loop(plants[r], excs[r], ctrl, actuator=act, sensors=sensors,
                                       outputs=outs).outputs[0, 0]
            scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
            assert np.max(np.abs(y - ref) / scale) < 1e-9


def test_stepwise_closed_loop_equals_the_compiled_one(paper):
    # a controller without a static gain (PD with derived velocities) takes the batched
    # per-step path; with the same law written as a static gain both paths agree
    from elevdesign.control.factory import actuator_model, pd_controller
    from elevdesign.sim.paired_closed_loop import closed_loop_paired_runs

    problem = load_problem(PAPER, ["simulation.duration_s=3"])
    plants = build_plants([car_parameters(problem, 800.0)] * 2,
                          actuators=problem.actuator.locations)
    excs = _rides(problem, 2)
    ctrl = pd_controller(problem)

    class NoGain:
        measurement_names, force_names = ctrl.measurement_names, ctrl.force_names
        sample_time_s = ctrl.sample_time_s
        reset, step = ctrl.reset, ctrl.step

    act = actuator_model(problem)
    fast = [y.copy() for _, y in closed_loop_paired_runs(plants, excs, ctrl, actuator=act)]
    slow = [y for _, y in closed_loop_paired_runs(plants, excs, NoGain(), actuator=act)]
    for a, b in zip(fast, slow, strict=True):
        assert np.max(np.abs(a - b) / np.maximum(np.abs(b).max(axis=0), 1e-300)) < 1e-9


# ---- draws and determinism ----------------------------------------------------------------

def test_sample_draws_depend_only_on_seed_and_index(paper):
    pop = population(paper)
    a = draw_samples(pop, 7, [0, 1, 2, 3, 4])
    b = draw_samples(pop, 7, [3, 1])
    for name in DRAW_COLUMNS:
        assert a[name][3] == b[name][0] and a[name][1] == b[name][1]
    lo, hi = paper.load.min_kg, paper.load.rated_kg
    many = draw_samples(pop, 7, range(400))
    assert np.all((many["load_kg"] >= lo) & (many["load_kg"] <= hi))
    ke = many["ke_x1_N_m"] / paper.shoes.value("ke_x", 1)
    assert ke.min() >= 0.9 - 1e-12 and ke.max() <= 1.1 + 1e-12
    assert np.std(np.log(many["psd_level_m3"])) == pytest.approx(0.5, rel=0.12)


def test_chunk_size_does_not_change_results(reference, tmp_path):
    other = run_montecarlo(_problem("montecarlo.chunk_size=5"), tmp_path / "c5", samples=8,
                           workers=0).columns
    _assert_same(reference, other)


def test_two_local_workers_give_the_same_results(reference, tmp_path):
    run = run_montecarlo(_problem(), tmp_path / "w2", samples=8, workers=2)
    assert run.engine == "LocalCluster(2 workers)"
    _assert_same(reference, run.columns)


def test_killed_run_resumes_to_the_same_results(reference, tmp_path):
    # a real kill (SIGKILL of the whole command) after its first chunks, then --resume; one
    # sample per chunk here (the reference has three: the chunking does not matter either)
    out = tmp_path / "killed"
    sets = [*(s for s in SMALL if "chunk" not in s), "montecarlo.chunk_size=1"]
    cmd = [sys.executable, "-m", "elevdesign", "montecarlo", str(PAPER), "--samples", "8",
           "--out", str(out), "--workers", "0", "--quiet", *_sets(sets)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "chunks").glob("chunk_*.parquet"))) >= 1:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list((out / "chunks").glob("chunk_*.parquet")))
    assert 1 <= done_before < 8, "the run was not killed part-way"
    problem = _problem(*sets)
    with pytest.raises(StudyMismatchError, match="add --resume"):
        run_montecarlo(problem, out, samples=8, workers=0)
    run = run_montecarlo(problem, out, samples=8, workers=0, resume=True)
    assert run.resumed_chunks == done_before and run.computed_chunks == 8 - done_before
    _assert_same(reference, run.columns)


def test_resume_refuses_another_study(reference, tmp_path):
    out = tmp_path / "s"
    run_montecarlo(_problem(), out, samples=4, workers=0)
    with pytest.raises(StudyMismatchError, match="seed: folder 0, now 1"):
        run_montecarlo(_problem(), out, samples=4, workers=0, seed=1, resume=True)


# ---- Dask: a killed worker, a real scheduler -----------------------------------------------

def test_a_killed_worker_does_not_change_the_study(reference, tmp_path):
    # 2-worker LocalCluster from the command line; one worker process is killed (SIGKILL)
    # while chunks are running: Dask reschedules its task, the study completes, same rows
    import psutil

    out = tmp_path / "kill_worker"
    cmd = [sys.executable, "-m", "elevdesign", "montecarlo", str(PAPER), "--samples", "8",
           "--out", str(out), "--workers", "2", "--quiet",
           *_sets(s for s in SMALL if "chunk" not in s),
           "--set", "montecarlo.chunk_size=1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    killed = None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and killed is None:
        workers = [c for c in parent.children(recursive=True)
                   if "multiprocessing" in " ".join(c.cmdline())]
        done = len(list((out / "chunks").glob("chunk_*.parquet"))) if out.exists() else 0
        if len(workers) >= 2 and done >= 1:
            killed = workers[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=180)
    assert killed is not None, "no worker was running to kill"
    assert proc.returncode == 0, stderr
    import pyarrow.parquet as pq
    table = pq.read_table(out / "samples.parquet")
    _assert_same(reference, {k: table.column(k).to_numpy() for k in table.column_names})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_real_scheduler_with_two_workers(reference, tmp_path):
    # `dask scheduler` and two `dask worker` processes on 127.0.0.1, joined with --scheduler
    from distributed import Client

    dask_cli = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.0)
        for _ in range(2):
            procs.append(subprocess.Popen([str(dask_cli), "worker", address, "--nthreads", "1",
                                           "--no-dashboard"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        out = tmp_path / "remote"
        rc = main(["montecarlo", str(PAPER), "--samples", "8", "--out", str(out),
                   "--scheduler", address, "--quiet", *_sets(SMALL)])
        assert rc == 0
        import pyarrow.parquet as pq
        table = pq.read_table(out / "samples.parquet")
        _assert_same(reference, {k: table.column(k).to_numpy() for k in table.column_names})
        assert address in (out / "summary.json").read_text()
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


# ---- the command and its report -----------------------------------------------------------

def test_montecarlo_command_writes_its_report(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["montecarlo", str(PAPER), "--samples", "6", "--out", str(out), "--workers", "0",
               "--controller", "pd", "--quiet", *_sets(SMALL)])
    assert rc == 0
    names = {p.name for p in out.iterdir()}
    assert {"REPORT.md", "summary.json", "samples.parquet", "study.json", "run.json",
            "a95_distribution.png", "tornado.png", "chunks"} <= names
    report = (out / "REPORT.md").read_text()
    assert "controller **pd**" in report and "Wilson" in report
    summary = json.loads((out / "summary.json").read_text())
    assert summary["summary"]["n_samples"] == 6
    assert "A95 above 10 mg in x or y" in capsys.readouterr().out
    reading = check_report_page(out)
    for e in summary["summary"]["exceedances"]:
        row = table_row(reading, e["event"])
        assert row[1] == f"{e['count']} / {e['n']}"
        assert row[2] == f"{e['probability']['value']:.2%}"
    assert "report.html" in json.loads((out / "run.json").read_text())["files"]
    # a second run into the same folder without --resume is refused with the reason (exit 2)
    rc = main(["montecarlo", str(PAPER), "--samples", "6", "--out", str(out), "--workers", "0",
               "--quiet", *_sets(SMALL)])
    assert rc == 2


def test_bad_montecarlo_fields_are_refused(tmp_path, capsys):
    rc = main(["montecarlo", str(PAPER), "--samples", "2", "--out", str(tmp_path / "b"),
               "--workers", "0", "--set", "montecarlo.scenario=pulse_x"])
    assert rc == 2
    assert "montecarlo.scenario" in capsys.readouterr().err
    rc = main(["montecarlo", str(PAPER), "--samples", "0", "--out", str(tmp_path / "c"),
               "--workers", "0"])
    assert rc == 2
    # the run-time estimate (1e6 samples of 30 s: hours) against --max-time, before any work
    capsys.readouterr()
    rc = main(["montecarlo", str(PAPER), "--samples", "1000000", "--out", str(tmp_path / "d"),
               "--max-time", "60"])
    assert rc == 2
    assert "--max-time" in capsys.readouterr().err and not (tmp_path / "d").exists()


# ---- statistics on known distributions ----------------------------------------------------

def test_wilson_interval_coverage_by_repetition():
    rng = np.random.default_rng(1)
    for p, n in ((0.05, 200), (0.3, 50)):
        k = rng.binomial(n, p, 4000)
        cover = np.mean([(lambda e: e.low <= p <= e.high)(wilson_interval(int(x), n, 0.95))
                         for x in k])
        assert 0.925 <= cover <= 0.975, (p, n, cover)
    e = wilson_interval(0, 300, 0.95)
    assert e.low == 0 and e.high == pytest.approx(0.0126, abs=2e-4)   # 3.84 / (300 + 3.84)


def test_percentile_and_mean_intervals_coverage_by_repetition():
    # log-normal samples of 300: the bootstrap intervals of P50 and P95 and the t interval of
    # the mean cover the true values ~95 % of the time (bootstrap percentile intervals of a
    # tail quantile under-cover a little at this size: accepted 0.88 .. 0.99)
    rng = np.random.default_rng(2)
    sigma = 0.4
    true = {50: 1.0, 95: float(np.exp(sigma * 1.6448536269514722))}
    true_mean = float(np.exp(sigma ** 2 / 2))
    hits = {50: 0, 95: 0, "mean": 0}
    reps = 200
    for _ in range(reps):
        x = np.exp(sigma * rng.standard_normal(300))
        for q in (50, 95):
            e = bootstrap_percentile(x, q, 0.95, 400, rng)
            hits[q] += e.low <= true[q] <= e.high
        m = mean_interval(x, 0.95)
        hits["mean"] += m.low <= true_mean <= m.high
    for key, h in hits.items():
        assert 0.88 <= h / reps <= 0.99, (key, h / reps)


def test_ecdf_band_and_spearman_interval_coverage():
    from scipy import stats

    rng = np.random.default_rng(3)
    inside, cover = 0, 0
    rho_true = 6 / np.pi * np.arcsin(0.6 / 2)         # Spearman of a normal pair with r = 0.6
    for _ in range(300):
        x = rng.standard_normal(200)
        v, F, band = ecdf_band(x, 0.95)
        true = stats.norm.cdf(v)
        below = np.concatenate([[0.0], F[:-1]])       # the ECDF just before each jump
        inside += bool(np.all(np.abs(F - true) <= band) and np.all(np.abs(below - true) <= band))
        y = 0.6 * x + 0.8 * rng.standard_normal(200)
        e = spearman_interval(x, y, 0.95)
        cover += e.low <= rho_true <= e.high
    assert inside / 300 >= 0.94          # DKW is conservative: measured ~0.97
    assert 0.92 <= cover / 300 <= 0.98


def test_degenerate_population_matches_the_exact_ride_h2(tmp_path):
    # every spread zero and one load: the samples differ only in their rail realisation, so the
    # mean square Wd floor acceleration over the population must equal the exact H2 of the
    # rail model (design.verify: Lyapunov, top/bottom delay) -- the whole chain (draws, rails,
    # simulation, Wd, RMS) against an independent frequency-domain answer. 24 rides of 30 s:
    # sampling error of the mean square ~4 %; measured: RMS +3.2 % (x), -1.6 % (y) of H2
    # (the rides start in equilibrium on the rails, not in the stationary state): 10 %.
    from elevdesign.design.model import variable_values
    from elevdesign.design.verify import exact_terms

    zero = ["montecarlo.psd_level_log_sigma=0", "montecarlo.joint_offset_log_sigma=0",
            "montecarlo.misalignment_rms_m=0", "montecarlo.load_offset_sigma_fraction=0",
            "montecarlo.ke_tolerance=0", "montecarlo.ce_tolerance=0", "montecarlo.kr_tolerance=0",
            "load.min_kg=800", "load.nominal_kg=800", "load.rated_kg=800",
            "montecarlo.duration_s=30",
            "montecarlo.chunk_size=8"]
    problem = load_problem(PAPER, zero)
    cols = run_montecarlo(problem, tmp_path / "h2", samples=24, workers=0).columns
    h2 = exact_terms(problem, variable_values(problem), [800.0], False)[0]
    for ax in ("x", "y"):
        rms = np.sqrt(np.mean(cols[f"rms_{ax}_mg"] ** 2)) * 9.80665e-3
        assert rms == pytest.approx(h2[f"ride_acc_{ax}"], rel=0.10)
    assert np.ptp(cols["load_kg"]) == 0 and np.ptp(cols["ke_x1_N_m"]) == 0


def test_ctrl_c_stops_a_study_at_once_and_keeps_its_chunks(tmp_path):
    # Ctrl-C in a terminal reaches the whole process group (the Dask workers too): the study
    # stops within 2 s with one line and exit 130, no worker prints a traceback, no process is
    # left, the finished chunks stay and --resume completes the study.
    out = tmp_path / "stopped"
    cmd = [sys.executable, "-m", "elevdesign", "montecarlo", str(PAPER), "--samples", "40",
           "--out", str(out), "--workers", "2", "--quiet",
           *_sets(s for s in SMALL if "chunk" not in s), "--set", "montecarlo.chunk_size=1"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(list((out / "chunks").glob("chunk_*.parquet"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the study ended before it could be stopped"
    t0 = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - t0 < 2.0
    assert proc.returncode == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1].startswith("elevdesign: stopped by SIGINT")
    assert process_group_ends(proc.pid, 5.0), "a worker outlived the study"
    done = len(list((out / "chunks").glob("chunk_*.parquet")))
    assert 2 <= done < 40
    problem = _problem(*(s for s in SMALL if "chunk" not in s), "montecarlo.chunk_size=1")
    run = run_montecarlo(problem, out, samples=40, workers=0, resume=True)
    assert run.resumed_chunks == done
    assert np.array_equal(run.columns["sample"], np.arange(40))
