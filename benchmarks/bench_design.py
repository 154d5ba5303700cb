"""Benchmark: robust design on the paper problem (2 cores).

Run: ``python benchmarks/bench_design.py``

Targets: robust passive design (with the static load cases' stroke budget) under 30 s,
co-design under 120 s, the Pareto front (8 stroke limits) under 3 min. Prints the wall time, the
time per IPOPT iteration and the number of model evaluations of each optimisation. The peer
measured in the same run is the brute-force grid over the same passive design space with
exact metrics (the obvious alternative to the optimiser): its time and its best worst case.
``--full`` also times the whole ``elevdesign design`` job (target 120 s).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from elevdesign import load_problem
from elevdesign.design.job import GAINS, PASSIVE, _grid
from elevdesign.design.model import VARIABLES, design_function, parameter_vector, variable_values
from elevdesign.design.optimize import optimize_design
from elevdesign.design.pareto import pareto_front
from elevdesign.design.verify import evaluate_design, exact_terms, worst_case
from elevdesign.problem.bundled import bundled_problem_path


def main() -> None:
    problem = load_problem(bundled_problem_path())
    loads = problem.load.envelope(problem.design.loads)
    vloads = problem.load.envelope(problem.design.verification_loads)
    base = variable_values(problem)
    F, names, _ = design_function(problem, False)
    refs_s = F(base, parameter_vector(problem, problem.load.nominal_kg))[0]
    refs = {k: v for k, v in exact_terms(problem, base, [problem.load.nominal_kg], False)[0].items()
            if k in names}
    runs = []
    t0 = time.perf_counter()
    robust = optimize_design(problem, PASSIVE, False, loads=loads, refs=refs_s, label="robust passive")
    runs.append(robust)
    _, names_a, _ = design_function(problem, True)
    refs_a = np.array([float(refs_s[names.index(n)]) for n in names_a])
    co = optimize_design(problem, PASSIVE + GAINS, True, loads=loads, start=robust.vector(),
                         refs=refs_a, label="co-design")
    runs.append(co)
    for r in runs:
        total_it = sum(s.iterations for s in r.starts)
        print(f"{r.label}: {r.time_s:.1f} s over {len(r.starts)} starts ({total_it} IPOPT "
              f"iterations, {r.time_per_iteration_s:.2f} s per iteration, {r.n_evaluations} "
              f"model evaluations), status {r.status}")
    print("targets: robust passive < 30 s, co-design < 120 s")
    w_opt = worst_case(evaluate_design(problem, robust.vector(), vloads, False, refs)).objective
    t1 = time.perf_counter()
    best, _ = _grid(problem, refs, loads)
    t_grid = time.perf_counter() - t1
    n = problem.design.grid_points ** len(PASSIVE)
    print(f"peer: brute-force grid, {n} designs x {len(loads)} loads, exact metrics: "
          f"{t_grid:.1f} s, best worst case {best:.4f}; optimiser's verified worst case "
          f"{w_opt:.4f} ({robust.time_s:.1f} s), ratio of times {t_grid / robust.time_s:.2f}")
    print(f"total {time.perf_counter() - t0:.1f} s; optimum: "
          + ", ".join(f"{v}={robust.values[v]:.4g}" for v in VARIABLES[:4]))
    t2 = time.perf_counter()
    front = pareto_front(problem, refs, np.asarray(refs_s).ravel())
    t_front = time.perf_counter() - t2
    print(f"Pareto front: {len(front)} stroke limits in {t_front:.1f} s (target 180 s): "
          + ", ".join(f"{p.stroke_limit_m * 1e3:g} mm -> {p.verified_worst_objective:.3f}"
                      + ("" if p.feasible else " (infeasible)") for p in front))
    if "--full" in sys.argv:
        from elevdesign.design.job import run_design

        t3 = time.perf_counter()
        report = run_design(problem)
        print(f"full design job: {time.perf_counter() - t3:.1f} s (target 120 s), converged "
              f"{report.all_converged}")


if __name__ == "__main__":
    main()
