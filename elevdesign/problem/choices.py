"""Every choice list of the tool, in one place: solvers, estimators, controllers, channels.

The problem specs, the controllers, the certificates and the command line all take their
allowed values from here, so a new solver or controller is added once.
"""

from __future__ import annotations

__all__ = ["COST_PRESETS", "QP_SOLVERS", "MPC_ESTIMATORS", "LMI_SOLVERS",
           "DEFAULT_LOAD_INTERVALS", "DEFAULT_TAYLOR_DEGREE", "CERTIFIED_CONTROLLERS",
           "CERTIFIED_OUTPUTS", "COMPARED_CONTROLLERS", "OPT_IN_CONTROLLERS", "PLACEMENTS",
           "PLACEMENT_CONTROLLERS",
           "AXIS_CHOICES", "ROLLER_MODELS",
           "QUASI_STATIC_COMMANDS"]

#: QP solvers of the MPC (each tested against a reference solution): DAQP through its own
#: interface with the workspace set up once (default), or through CasADi's conic interface
#: (DAQP, qpOASES, OSQP on the condensed QP; HPIPM on the sparse one)
QP_SOLVERS: tuple[str, ...] = ("daqp", "daqp_casadi", "qpoases", "osqp", "hpipm")
#: cost presets of the MPC and the LQG (``[control.mpc] cost``), with their meaning
COST_PRESETS: dict[str, str] = {
    "displacement": "floor acceleration and car displacement, unweighted (clearance first)",
    "comfort": "ISO 2631-1 Wd-weighted floor acceleration (what passengers feel; the A95 signal)",
}
#: where the MPC's state comes from
MPC_ESTIMATORS: tuple[str, ...] = ("kalman", "full_state")
#: SDP solvers of the LMI certificates (through cvxpy): ``ipm`` the built-in
#: normal-equations interior-point method (:mod:`elevdesign.certify.normal_ipm`; Clarabel
#: where it cannot decide), Clarabel, SCS
LMI_SOLVERS: tuple[str, ...] = ("ipm", "clarabel", "scs")
#: a dynamic law's H-infinity / H2 interval certificates: equal load intervals of the
#: envelope, and the degree of the loop's Taylor model in the load on each
#: (:mod:`elevdesign.certify.law_envelope`)
DEFAULT_LOAD_INTERVALS = 2
DEFAULT_TAYLOR_DEGREE = 8
#: linear controllers ``elevdesign certify`` can certify (``robust``: synthesise the gain)
CERTIFIED_CONTROLLERS: tuple[str, ...] = ("passive", "pd", "skyhook", "lqr", "robust",
                                          "lqg_comfort", "mpc_comfort")
#: performance channels of the certificates, with their meaning
CERTIFIED_OUTPUTS: dict[str, str] = {
    "displacement": "car displacement at the four shoes, x and y (mm per mm of rail)",
    "acceleration": "floor acceleration x and y (m/s^2 per mm of rail)",
    "comfort": "Wd-weighted (ISO 2631-1) floor acceleration x and y, the A95 signals "
               "(m/s^2 per mm of rail)",
}
#: controllers of ``elevdesign compare``, with their labels
COMPARED_CONTROLLERS: dict[str, str] = {
    "passive": "passive",
    "pd": "PD + compensation (paper)",
    "pd_filtered": "PD + compensation, washout + compensation low-pass",
    "skyhook": "sky-hook",
    "lqr": "LQR, full state, saturated",
    "robust_lmi": "robust LMI gain (state feedback, saturated)",
    "mpc_full_state": "MPC, full state",
    "mpc_kf_no_disturbance": "MPC + Kalman filter, no rail model",
    "mpc_kf": "MPC + Kalman filter + rail estimate",
    "mpc_kf_preview": "MPC + Kalman filter + rail estimate + preview",
    "lqg_comfort": "comfort LQG (Wd-weighted, Kalman filter), saturated",
    "mpc_comfort": "comfort MPC (Wd-weighted, Kalman filter + rail estimate)",
    "mpc_comfort_preview": "comfort MPC + rail preview (kinematic rail estimate; weighed load)",
    "mpc_comfort_map": "comfort MPC + rail map (surveyed on an earlier run; weighed load)",
    "perfect_information": "reference: preview MPC on perfect information (not a car)",
    "clairvoyant": "clairvoyant bound",
    "clairvoyant_comfort": "comfort bound (clairvoyant, comfort cost)",
}
#: compared only when asked for (``--controllers``): the comfort MPC with rail preview, whose
#: rides and simulated corner rides would take ``compare`` past its 5-minute budget, and whose
#: robustness to the spring/damper tolerance is shown by simulation only (its kinematic rail
#: estimate rides every ke/ce +/-25 % corner of the bundled rides; the filter source needs a
#: washout tuned by simulation): a research controller (docs/ACTIVE_SHOE.md, "Rail preview")
#: and the perfect-information reference of that MPC (rides only; what no causal controller
#: with the car's information can beat by much: :mod:`elevdesign.control.perfect_information`),
#: and the comfort MPC with a rail map, which needs a survey run of the hoistway
#: (:mod:`elevdesign.control.rail_map`; rides only, a survey run per realisation)
OPT_IN_CONTROLLERS: tuple[str, ...] = ("mpc_comfort_preview", "perfect_information",
                                       "mpc_comfort_map")
#: actuator placements of ``elevdesign placement``: name -> active shoes (1, 3 top; 2, 4
#: bottom; 1, 2 left; 3, 4 right)
PLACEMENTS: dict[str, tuple[int, ...]] = {
    "shoe1": (1,), "shoe2": (2,), "shoe3": (3,), "shoe4": (4,),
    "top": (1, 3), "bottom": (2, 4), "all": (1, 2, 3, 4),
}
#: controllers of ``elevdesign placement`` (``[placement] controller``), with their labels
PLACEMENT_CONTROLLERS: dict[str, str] = {
    "comfort_mpc": "comfort MPC",
    "comfort_mpc_map": "comfort MPC + rail map",
}
#: axis settings of actuators and scenarios
AXIS_CHOICES: tuple[str, ...] = ("x", "y", "xy")

#: controllers ``elevdesign montecarlo`` can simulate (static laws, compiled closed loop)
MONTECARLO_CONTROLLERS = ("passive", "pd", "skyhook")

#: roller models of the car: with mass (the paper's), or massless (quasi-static, first order)
ROLLER_MODELS: tuple[str, ...] = ("inertial", "quasi_static")
#: commands that take quasi-static rollers (the others are built on the inertial model)
QUASI_STATIC_COMMANDS: tuple[str, ...] = ("simulate", "modes", "static")
