"""Why an optimum is what it is: the constraints that bind, with their Lagrange multipliers as
sensitivities, and every variable that sits on a bound of the search.

IPOPT's multipliers of the epigraph problem (:mod:`elevdesign.design.optimize`) are the
derivatives of the optimal worst case ``t*`` with respect to each constraint's right-hand
side. A stroke constraint is ``c / (m L) - 1 <= 0`` (``L`` the stroke limit, ``m`` the
margin): relaxing ``L`` by ``dL`` moves its right-hand side by ``dL / L`` where it binds, so
``dt* = -sum(lambda) dL / L`` over every constraint that involves the stroke limit -- the
first-order gain of a larger limit. The same for the motor force and the RMS force. A
variable on a bound: ``lambda_x`` (per unit of the scaled variable ``s`` in [0, 1]) times the
scaled move of the bound.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..problem.specs import Problem
from .optimize import OptimizationResult

__all__ = ["BindingConstraint", "BoundFlag", "Sensitivities", "sensitivities"]

#: a constraint binds when its normalised value is above this (0 = on the limit)
ACTIVE_TOLERANCE = 1e-3
#: a variable sits on a bound when within this fraction of its range
BOUND_TOLERANCE = 1e-4


@dataclass(frozen=True)
class BindingConstraint:
    """One constraint active at the optimum.

    Attributes
    ----------
    label : str
        What it is and at which load (e.g. ``"stroke budget sill_loading + pulse at y1 @ 0 kg"``).
    multiplier : float
        IPOPT's Lagrange multiplier (d worst-case objective / d normalised right-hand side).
    limit : str
        The limit it involves: ``stroke``, ``force``, ``rms_force``, ``roller`` (preload) or
        ``modal``.
    """

    label: str
    multiplier: float
    limit: str


@dataclass(frozen=True)
class BoundFlag:
    """A free variable on a bound of the search.

    Attributes
    ----------
    variable : str
        Design variable name.
    bound : str
        ``"lower"`` or ``"upper"``.
    value : float
        The bound's value (SI).
    reason : str
        The physical limit the problem file says the bound stands for ("" if none: then it
        is only a bound of the search, and the answer is not one).
    gain_pct_per_10pct : float
        First-order change of the worst case, %, if the bound moved 10 % of its value outward.
    """

    variable: str
    bound: str
    value: float
    reason: str
    gain_pct_per_10pct: float


@dataclass(frozen=True)
class Sensitivities:
    """Binding constraints, what relaxing each limit buys, and variables on bounds.

    Attributes
    ----------
    objective : float
        The optimiser's worst-case objective (smoothed).
    binding : list of BindingConstraint
        Active constraints with a positive multiplier, largest first.
    gain_pct : dict of str to float
        Limit -> first-order change of the worst case, %, for: ``stroke_per_mm`` (1 mm more
        stroke limit), ``force_per_10pct`` (10 % more motor force), ``rms_force_per_10pct``,
        ``roller_preload_per_10pct``.
    bounds : list of BoundFlag
        Free variables on a bound.
    """

    objective: float
    binding: list[BindingConstraint] = field(default_factory=list)
    gain_pct: dict[str, float] = field(default_factory=dict)
    bounds: list[BoundFlag] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict.

        Returns
        -------
        dict
        """
        return asdict(self)


def sensitivities(problem: Problem, opt: OptimizationResult) -> Sensitivities:
    """Binding constraints and bounds of an optimum, with first-order sensitivities.

    Parameters
    ----------
    problem : Problem
        The study the optimum belongs to (its limits and design bounds).
    opt : OptimizationResult
        The optimiser's result (its best start carries the multipliers).

    Returns
    -------
    Sensitivities
    """
    best = min([s for s in opt.starts if s.success] or opt.starts, key=lambda s: s.objective)
    lam = np.asarray(best.multipliers)
    g = np.asarray(best.constraint_values)
    t = max(abs(opt.objective), 1e-300)
    binding = [BindingConstraint(opt.constraint_labels[k], float(lam[k]),
                                 opt.constraint_limits[k])
               for k in np.argsort(-lam) if lam[k] > 1e-9 and g[k] > -ACTIVE_TOLERANCE]
    act = problem.actuator
    total = {name: sum(b.multiplier for b in binding if b.limit == name)
             for name in ("stroke", "force", "rms_force", "roller")}
    gain = {"stroke_per_mm": -100 * total["stroke"] * (1e-3 / act.stroke_limit_m) / t,
            "force_per_10pct": -100 * total["force"] * 0.1 / t,
            "rms_force_per_10pct": -100 * total["rms_force"] * 0.1 / t,
            "roller_preload_per_10pct": -100 * total["roller"] * 0.1 / t}
    bounds = []
    lam_x = np.asarray(best.bound_multipliers)
    for k, name in enumerate(opt.free):
        lo, hi, v = opt.lower[name], opt.upper[name], opt.values[name]
        span = hi - lo
        if span <= 0:
            continue
        var = getattr(problem.design.variables, name)
        for side, at, reason in (("lower", lo, var.lower_reason), ("upper", hi, var.upper_reason)):
            if abs(v - at) <= BOUND_TOLERANCE * span:
                ds = 0.1 * abs(at) / span          # the bound moved 10 % outward, scaled units
                bounds.append(BoundFlag(name, side, float(at), reason,
                                        float(-100 * abs(lam_x[k]) * ds / t)))
    return Sensitivities(objective=float(opt.objective), binding=binding, gain_pct=gain,
                         bounds=bounds)
