"""The Pareto front of the robust passive design: verified worst-case objective against the
stroke limit (the budget every static case and the pulse share).

Each point re-runs the robust passive design with ``actuator.stroke_limit_m`` set to one value
of the sweep (continuation: each from the previous optimum, one start) and verifies it with
exact metrics at the verification loads, static cases included.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..problem.specs import Problem
from .model import PASSIVE, VARIABLES, design_function
from .optimize import optimize_design
from .verify import evaluate_design, worst_case

__all__ = ["ParetoPoint", "pareto_front", "DEFAULT_STROKE_LIMITS_M"]

#: the sweep of ``elevdesign design --pareto``: 6 to 20 mm
DEFAULT_STROKE_LIMITS_M: tuple[float, ...] = (0.006, 0.008, 0.010, 0.012, 0.014, 0.016, 0.018,
                                              0.020)


@dataclass(frozen=True)
class ParetoPoint:
    """One robust passive design at one stroke limit (SI).

    Attributes
    ----------
    stroke_limit_m : float
        The stroke limit it was designed for.
    values : dict of str to float
        ke/ce per axis (N/m, N s/m).
    verified_worst_objective : float
        Exact worst case over the verification loads.
    worst_load_kg : float
        Where.
    budget_stroke_m : float
        Largest static + dynamic stroke over loads, cases and shoes.
    feasible : bool
        Every constraint met at every verification load.
    converged : bool
        IPOPT's status was a success.
    """

    stroke_limit_m: float
    values: dict[str, float]
    verified_worst_objective: float
    worst_load_kg: float
    budget_stroke_m: float
    feasible: bool
    converged: bool

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict.

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)


def pareto_front(problem: Problem, refs: dict[str, float], smooth_refs: np.ndarray,
                 stroke_limits_m: Sequence[float] = DEFAULT_STROKE_LIMITS_M,
                 progress: Callable[[str], None] | None = None) -> list[ParetoPoint]:
    """Robust passive designs over a sweep of stroke limits, each verified exactly.

    Parameters
    ----------
    problem : Problem
        The study (its own stroke limit is replaced point by point).
    refs : dict of str to float
        Exact normalisation of each objective term (the design job's).
    smooth_refs : numpy.ndarray
        The optimiser's normalisation (the design job's).
    stroke_limits_m : sequence of float
        Stroke limits, m.
    progress : callable, optional
        Called with a line per point.

    Returns
    -------
    list of ParetoPoint
    """
    fn = design_function(problem, False)
    loads = problem.load.envelope(problem.design.loads)
    vloads = problem.load.envelope(problem.design.verification_loads)
    start = None
    points = []
    for k, limit in enumerate(stroke_limits_m):
        p = dataclasses.replace(problem, actuator=dataclasses.replace(problem.actuator,
                                                                       stroke_limit_m=limit))
        opt = optimize_design(p, PASSIVE, False, loads=loads, start=start, refs=smooth_refs,
                              multistart=1, function=fn, label=f"pareto {limit * 1e3:g} mm")
        values = opt.vector()
        evals = evaluate_design(p, values, vloads, False, refs)
        worst = worst_case(evals)
        points.append(ParetoPoint(
            stroke_limit_m=float(limit),
            values={v: float(values[VARIABLES.index(v)]) for v in PASSIVE},
            verified_worst_objective=float(worst.objective), worst_load_kg=worst.load_kg,
            budget_stroke_m=float(max(e.budget_stroke_m for e in evals)),
            feasible=all(e.feasible for e in evals), converged=opt.success))
        start = values
        if progress is not None:
            progress(f"pareto {k + 1}/{len(stroke_limits_m)}: stroke limit {limit * 1e3:g} mm -> "
                     f"worst objective {worst.objective:.4f} ({opt.status})")
    return points
