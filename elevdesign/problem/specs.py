"""The typed, frozen description of one elevator car study: every section of a problem file.

Every value is SI; the unit of each field is in its name or in its ``spec`` (and in the
file's comments). Each field's default and allowed range live here and nowhere else
(docs/PROBLEM_FILE.md is generated from these classes). Reading and validating a file is
:mod:`elevdesign.problem.loader`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ModelError, ProblemError
from .choices import (
    AXIS_CHOICES,
    COST_PRESETS,
    MPC_ESTIMATORS,
    PLACEMENT_CONTROLLERS,
    PLACEMENTS,
    QP_SOLVERS,
    ROLLER_MODELS,
)
from .schema import spec

__all__ = [
    "ActuatorSpec", "SensorSpec", "PDSpec", "SkyhookSpec", "ControlSpec", "DesignSpec",
    "DesignVariable", "DesignVariables", "DesignWeights",
    "CarSpec", "ShoeOverride", "ShoeSpec", "LoadSpec", "SimulationSpec", "PulseScenario",
    "StepScenario", "RideScenario", "CounterweightPassScenario", "Scenario", "Problem",
    "SCENARIO_KINDS", "MPCSpec",
    "CompareSpec", "RideEvaluationSpec", "RailMapSpec", "MonteCarloSpec", "SuspensionSpec", "resolve_load",
    "OVERLOAD_FACTOR", "EccentricLoadCase",
    "SillLoadCase", "RailOffsetCase", "SteadyForceCase", "StaticCase", "STATIC_KINDS",
]

_SHOE_IDS = (1, 2, 3, 4)


@dataclass(frozen=True)
class CarSpec:
    """The empty car (car + frame as one rigid body), about its own centre of mass."""

    mass_kg: float = spec("kg", low=10, high=1e5,
                          doc="car + frame mass, empty (>= 10 kg: a physical car; near zero "
                              "the equations of motion are singular)")
    Jx_kg_m2: float = spec("kg m^2", low=0.1, high=1e6,
                           doc="inertia about the x axis (pitch)")
    Jy_kg_m2: float = spec("kg m^2", low=0.1, high=1e6,
                           doc="inertia about the y axis (tilt)")
    Jz_kg_m2: float = spec("kg m^2", low=0.1, high=1e6,
                           doc="inertia about the vertical z axis (yaw)")
    a_m: float = spec("m", low=0, high=20, low_open=True,
                      doc="height of the top shoes above the empty car's centre of mass")
    b_m: float = spec("m", low=0, high=20, low_open=True,
                      doc="depth of the bottom shoes below the empty car's centre of mass")
    d_m: float = spec("m", low=0, high=10, low_open=True,
                      doc="half distance between the rails (x) from the car centreline")

    @property
    def shoe_spacing_m(self) -> float:
        """Height between the top and the bottom shoes, ``a + b``, m (the same with any load:
        a load moves the centre of mass, not the shoes)."""
        return self.a_m + self.b_m


def _stiffness(doc: str, default: Any = dataclasses.MISSING) -> Any:
    return spec("N/m", low=0, high=1e9, low_open=True, doc=doc, default=default)


def _damping(doc: str, default: Any = dataclasses.MISSING) -> Any:
    return spec("N s/m", low=0, high=1e7, doc=doc, default=default)


@dataclass(frozen=True)
class ShoeOverride:
    """Per-shoe values that replace the common ones in :class:`ShoeSpec` (any subset)."""

    ke_x: float | None = _stiffness("shoe spring, x", default=None)
    ke_y: float | None = _stiffness("shoe spring, y", default=None)
    ce_x: float | None = _damping("shoe damper, x", default=None)
    ce_y: float | None = _damping("shoe damper, y", default=None)
    kr_x: float | None = _stiffness("roller tyre stiffness, x", default=None)
    kr_y: float | None = _stiffness("roller tyre stiffness, y", default=None)
    cr_x: float | None = _damping("roller tyre damping, x", default=None)
    cr_y: float | None = _damping("roller tyre damping, y", default=None)
    roller_mass_kg: float | None = spec("kg", low=0.01, high=1e3,
                                        doc="roller mass", default=None)


@dataclass(frozen=True)
class ShoeSpec:
    """Guide shoes: spring/damper car-to-roller, tyre roller-to-rail, per axis."""

    ke_x: float = _stiffness("shoe spring (passive shock absorber), x")
    ke_y: float = _stiffness("shoe spring (passive shock absorber), y")
    ce_x: float = _damping("shoe damper, x")
    ce_y: float = _damping("shoe damper, y")
    kr_x: float = _stiffness("roller tyre stiffness, x")
    kr_y: float = _stiffness("roller tyre stiffness, y")
    cr_x: float = _damping("roller tyre damping, x")
    cr_y: float = _damping("roller tyre damping, y")
    roller_mass_kg: float = spec("kg", low=0.01, high=1e3,
                                  doc="roller (guide wheel) mass (>= 10 g: lighter rollers on "
                                      "real tyres are modes the simulation cannot resolve)")
    roller_preload_N: float = spec("N", low=0, low_open=True, high=1e6, default=2000.0,
                                   doc="roller preload against the rail: static + dynamic "
                                       "roller force above it lifts the roller off")
    roller_model: str = spec(choices=ROLLER_MODELS, default="inertial",
                             doc="'inertial' (rollers with mass) or 'quasi_static' (massless "
                                 "rollers, first order; for very stiff tyres or very light "
                                 "rollers; roller_mass_kg then unused; simulate, modes and "
                                 "static only)")
    shoe1: ShoeOverride | None = None
    shoe2: ShoeOverride | None = None
    shoe3: ShoeOverride | None = None
    shoe4: ShoeOverride | None = None

    def value(self, name: str, shoe: int) -> float:
        """Value of ``name`` (e.g. ``"ke_x"``) at ``shoe`` (1-4), override first.

        Parameters
        ----------
        name : str
            Field name, e.g. ``"ke_x"``.
        shoe : int
            Shoe 1-4.
        """
        override = getattr(self, f"shoe{shoe}")
        if override is not None and getattr(override, name) is not None:
            return float(getattr(override, name))
        return float(getattr(self, name))


@dataclass(frozen=True)
class LoadSpec:
    """Passenger load envelope and how the load sits in the car (DEFAULTS.md)."""

    rated_kg: float = spec("kg", low=0, high=1e5, low_open=True, doc="rated load")
    min_kg: float = spec("kg", low=0, high=1e5, doc="lightest load of the envelope")
    nominal_kg: float = spec("kg", low=0, high=1e5,
                             doc="load used when a command is given no --load")
    floor_width_x_m: float = spec("m", low=0, high=10, low_open=True, doc="car floor width (x)")
    floor_depth_y_m: float = spec("m", low=0, high=10, low_open=True, doc="car floor depth (y)")
    cg_height_above_floor_m: float = spec("m", low=0, high=5, low_open=True,
                                          doc="height of the load's centre of mass above the floor")
    floor_height_above_bottom_shoes_m: float = spec(
        "m", low=-10, high=10, doc="floor height relative to the bottom shoes", default=0.0)
    offset_x_m: float = spec("m", low=-5, high=5, default=0.0,
                             doc="load centre offset from the floor centre, x")
    offset_y_m: float = spec("m", low=-5, high=5, default=0.0,
                             doc="load centre offset from the floor centre, y")

    def envelope(self, n: int) -> np.ndarray:
        """``n`` loads spread evenly over the envelope, both ends included, kg.

        Parameters
        ----------
        n : int
            Number of loads (1: the lightest load only).

        Returns
        -------
        numpy.ndarray
            ``min_kg .. rated_kg``, shape (n,).
        """
        return np.array([self.min_kg]) if n == 1 else np.linspace(self.min_kg, self.rated_kg, n)

    def at_fractions(self, fractions: Sequence[float]) -> tuple[float, ...]:
        """Loads at ``fractions`` of the envelope (0: ``min_kg``, 1: ``rated_kg``), kg.

        Parameters
        ----------
        fractions : sequence of float
            Positions in the envelope, each in [0, 1].

        Returns
        -------
        tuple of float
            One load per fraction, kg.
        """
        lo, hi = self.min_kg, self.rated_kg
        return tuple(float(lo + f * (hi - lo)) for f in fractions)


@dataclass(frozen=True)
class SuspensionSpec:
    """Gravity and the ropes the car hangs from (not in the paper; docs/MODEL.md)."""

    gravity_m_s2: float = spec("m/s^2", low=0, high=20, default=9.80665,
                               doc="gravitational acceleration (0: no gravity or rope terms, "
                                   "the paper's model)")
    hitch_x_m: float = spec("m", low=-5, high=5, default=0.0,
                            doc="rope hitch offset from the car centreline, x")
    hitch_y_m: float = spec("m", low=-5, high=5, default=0.0,
                            doc="rope hitch offset from the car centreline, y")
    hitch_height_m: float | None = spec(
        "m", low=-20, high=50, default=None, none_means="car.a_m",
        doc="rope hitch height above the empty car's centre of mass (default car.a_m: the "
            "crosshead at the top-shoe level)")
    rope_length_m: float = spec("m", low=0.5, high=2000, default=200.0,
                                doc="free rope length from the hitch to the sheave (changes "
                                    "with the car's position in the shaft)")

    def hitch_height(self, car: CarSpec) -> float:
        """Hitch height above the empty car's centre of mass, m.

        Parameters
        ----------
        car : CarSpec
            The empty car (its top-shoe height is the default).

        Returns
        -------
        float
        """
        return car.a_m if self.hitch_height_m is None else float(self.hitch_height_m)


@dataclass(frozen=True)
class SimulationSpec:
    """Time grid of simulations."""

    duration_s: float = spec("s", low=0, high=3600, low_open=True, doc="simulated time")
    dt_s: float = spec("s", low=0, high=0.1, low_open=True,
                       doc="sample time of the exact (zero-order-hold) discretisation")

    @property
    def n_steps(self) -> int:
        """Number of sample intervals in the simulation."""
        return int(round(self.duration_s / self.dt_s))


_AXIS = AXIS_CHOICES


@dataclass(frozen=True)
class ActuatorSpec:
    """The active shock absorber: a linear motor beside the passive spring at one shoe."""

    shoe: int = spec(low=1, high=4, default=1, doc="active shoe (1-4); paper: one of four")
    axes: str = spec(choices=_AXIS, default="xy", doc="axes the motor acts in")
    force_limit_N: float = spec("N", low=0, low_open=True, high=1e6, default=300.0,
                                doc="force limit per axis (saturation)")
    lag_s: float = spec("s", low=0, high=1.0, default=0.002,
                        doc="first-order current-loop time constant (0 = none)")
    sample_time_s: float = spec("s", low=0, low_open=True, high=0.1, default=0.001,
                                doc="controller sample time (sample-and-hold)")
    stroke_limit_m: float = spec("m", low=0, low_open=True, high=1.0, default=0.01,
                                 doc="usable relative car-to-roller travel, +/-")

    @property
    def locations(self) -> tuple[tuple[str, int], ...]:
        """(axis, shoe) pairs where the motor acts."""
        return tuple((ax, self.shoe) for ax in ("x", "y") if ax in self.axes)


@dataclass(frozen=True)
class SensorSpec:
    """What the controller measures, and how well. Default: the car's real sensors --
    accelerometers and gap sensors at every shoe, with noise, bias, resolution and one
    controller sample of delay (figures and sources in docs/DEFAULTS.md); a law that reads
    any other signal gets it from the Kalman filter's estimate. ``ideal = true``: every law
    reads any signal exactly and at once (the paper's assumption; reports say so)."""

    ideal: bool = spec(default=False,
                       doc="true: ideal sensors (every signal readable, exact, no delay; the "
                           "levels below are ignored); false: the car's real sensors")
    displacement_noise_m: float = spec("m", low=0, high=0.1, default=5.0e-6,
                                       doc="RMS white noise on displacement signals (gap "
                                           "sensors; docs/DEFAULTS.md)")
    displacement_resolution_m: float = spec("m", low=0, high=0.1, default=5.0e-6,
                                            doc="resolution (quantisation step) of "
                                                "displacement signals, modelled as its "
                                                "quantisation noise q/sqrt(12)")
    velocity_noise_m_s: float = spec("m/s", low=0, high=10, default=0.0,
                                     doc="RMS white noise on velocity signals (ideal "
                                         "sensors only: a car has no velocity sensor)")
    acceleration_noise_m_s2: float = spec("m/s^2", low=0, high=100, default=6.2e-3,
                                          doc="RMS white noise on acceleration signals "
                                              "(MEMS accelerometer class; docs/DEFAULTS.md)")
    acceleration_bias_m_s2: float = spec("m/s^2", low=0, high=100, default=0.02,
                                         doc="RMS of each accelerometer's constant bias, "
                                             "drawn per run (residual offset drift)")
    delay_s: float = spec("s", low=0, high=1.0, default=1.0e-3,
                          doc="measurement delay (default one controller sample)")
    seed: int = spec(low=0, high=2**32 - 1, default=0, doc="seed of the sensor noise and bias")
    derive_velocity: bool = spec(default=False,
                                 doc="velocities by differencing displacements (no velocity sensor)")


@dataclass(frozen=True)
class PDSpec:
    """Gains of the paper's PD + disturbance-compensation law (docs/MODEL.md)."""

    kp_x_N_m: float = spec("N/m", low=0, high=1e8, default=4.0e4, doc="PD stiffness gain, x")
    kp_y_N_m: float = spec("N/m", low=0, high=1e8, default=4.0e4, doc="PD stiffness gain, y")
    kd_x_N_s_m: float = spec("N s/m", low=0, high=1e7, default=4000.0, doc="PD damping gain, x")
    kd_y_N_s_m: float = spec("N s/m", low=0, high=1e7, default=4000.0, doc="PD damping gain, y")
    compensation_gain: float = spec(low=0, high=2, default=1.0,
                                    doc="fraction of the passive force compensated")
    washout_hz: float = spec("Hz", low=0, high=50, default=0.3,
                             doc="filtered variant ('pd_filtered' in compare; the paper's law "
                                 "'pd' has no filter): corner of the first-order high-pass on "
                                 "the motor force, so a permanent rail offset does not hold "
                                 "the motor at its limit (0: off)")
    compensation_lowpass_hz: float = spec("Hz", low=0, high=400, default=2.0,
                                          doc="filtered variant: corner of the first-order "
                                              "low-pass on the compensation, so the passive "
                                              "damper still damps the ~7 Hz roller mode that "
                                              "the full compensation leaves undamped (0: off)")


@dataclass(frozen=True)
class SkyhookSpec:
    """Sky-hook damping gains."""

    c_x_N_s_m: float = spec("N s/m", low=0, high=1e7, default=5000.0, doc="sky-hook damping, x")
    c_y_N_s_m: float = spec("N s/m", low=0, high=1e7, default=5000.0, doc="sky-hook damping, y")


@dataclass(frozen=True)
class DesignVariable:
    """Bounds of one design variable; ``fixed`` keeps it at the problem's current value."""

    lower: float = spec(low=0, high=1e9, doc="lower bound (unit of the variable)")
    upper: float = spec(low=0, high=1e9, doc="upper bound (unit of the variable)")
    fixed: bool = spec(default=False, doc="keep at the problem's value")
    lower_reason: str = spec(default="", doc="the physical limit the lower bound stands for "
                                             "(empty: a bound of the search only)")
    upper_reason: str = spec(default="", doc="the physical limit the upper bound stands for "
                                             "(empty: a bound of the search only)")


#: DEFAULTS.md: the damper rate a guide shoe can house
_DAMPER_LIMIT = ("the largest damping rate of a damper that fits a guide shoe (assumption: "
                 "compact dampers of elevator roller guides are of order 1-5 kN s/m; "
                 "docs/DEFAULTS.md)")


def _var(lower: float, upper: float, doc: str, upper_reason: str = "") -> Any:
    return dataclasses.field(default=DesignVariable(lower, upper, upper_reason=upper_reason),
                             metadata={"doc": doc})


@dataclass(frozen=True)
class DesignVariables:
    """The design variables: passive shoe (per axis, common to the four shoes) and gains."""

    ke_x: DesignVariable = _var(1.0e4, 1.5e5, "shoe spring x, N/m")
    ke_y: DesignVariable = _var(1.0e4, 1.5e5, "shoe spring y, N/m")
    ce_x: DesignVariable = _var(50.0, 5000.0, "shoe damper x, N s/m", _DAMPER_LIMIT)
    ce_y: DesignVariable = _var(50.0, 5000.0, "shoe damper y, N s/m", _DAMPER_LIMIT)
    kp_x: DesignVariable = _var(0.0, 2.0e5, "PD stiffness gain x, N/m")
    kp_y: DesignVariable = _var(0.0, 2.0e5, "PD stiffness gain y, N/m")
    kd_x: DesignVariable = _var(0.0, 2.0e4, "PD damping gain x, N s/m")
    kd_y: DesignVariable = _var(0.0, 2.0e4, "PD damping gain y, N s/m")
    compensation_gain: DesignVariable = _var(0.0, 1.0, "compensation gain, -")


@dataclass(frozen=True)
class DesignWeights:
    """Weights of the objective terms; each term is normalised by its value for the
    problem's own (baseline) design at the nominal load, so weights are dimensionless."""

    ride_acc: float = spec(low=0, high=1e6, default=1.0,
                           doc="Wd-weighted floor acceleration RMS under the ride spectrum (H2)")
    pulse_peak: float = spec(low=0, high=1e6, default=1.0, doc="peak |x|, |y| under the pulse")
    pulse_iae: float = spec(low=0, high=1e6, default=1.0, doc="IAE of x, y under the pulse")
    step_peak: float = spec(low=0, high=1e6, default=0.0, doc="peak |x|, |y| under the step")
    step_iae: float = spec(low=0, high=1e6, default=0.0,
                           doc="IAE of x, y about their final value under the step")
    settling: float = spec(low=0, high=1e6, default=0.0,
                           doc="settling proxy: ITAE (integral of t |x|) under the pulse")


@dataclass(frozen=True)
class DesignSpec:
    """Robust design settings (``elevdesign design``)."""

    loads: int = spec(low=1, high=50, default=3, doc="design loads spread over the envelope")
    verification_loads: int = spec(low=2, high=1000, default=21,
                                   doc="loads of the exact re-simulation of each optimum")
    dt_s: float = spec("s", low=0, low_open=True, high=0.1, default=0.02,
                       doc="sample time of the discretised trajectories in the optimiser")
    pulse_scenario: str = spec(default="pulse_xy", doc="scenario of the pulse terms")
    step_scenario: str = spec(default="step_xy", doc="scenario of the step terms")
    ride_scenario: str = spec(default="ride_10", doc="scenario whose rail spectrum is used")
    aero_scenario: str = spec(default="", doc="counterweight-passing scenario inside the stroke "
                                              "budget and roller check (empty: none)")
    ride_peak_factor: float = spec(low=0, high=10, default=3.5,
                                   doc="ride extreme in the stroke budget and roller check: "
                                       "this many RMS of the stroke (and roller force) under "
                                       "the ride spectrum (3.5: the mean largest stroke of a "
                                       "60 s run, docs/DESIGN.md; 0: the ride is left out)")
    multistart: int = spec(low=1, high=20, default=2, doc="optimiser starts")
    seed: int = spec(low=0, high=2**32 - 1, default=0, doc="seed of the extra starts")
    max_iterations: int = spec(low=1, high=10000, default=300, doc="IPOPT iteration limit")
    smooth_max_sharpness: float = spec(low=1, high=1e5, default=200.0,
                                       doc="log-sum-exp sharpness on normalised signals")
    grid_points: int = spec(low=2, high=20, default=4,
                            doc="values per free variable of the brute-force check")
    max_rms_force_N: float = spec("N", low=0, low_open=True, high=1e6, default=100.0,
                                  doc="RMS motor force limit under the ride spectrum")
    constraint_margin: float = spec(low=0.5, high=1.0, default=0.95,
                                    doc="the optimiser keeps strokes and forces below this "
                                        "fraction of their limits (its 20 ms trajectories miss "
                                        "peaks between samples); verification uses the full limit")
    min_damping_ratio: float = spec(low=0, high=1, default=0.0,
                                    doc="lowest damping ratio allowed for any mode (0: off)")
    lowest_frequency_min_hz: float = spec("Hz", low=0, high=100, default=0.0,
                                          doc="lowest natural frequency must be above this")
    lowest_frequency_max_hz: float = spec("Hz", low=0, high=1000, default=1000.0,
                                          doc="lowest natural frequency must be below this")
    variables: DesignVariables = DesignVariables()
    weights: DesignWeights = DesignWeights()


@dataclass(frozen=True)
class MPCSpec:
    """Linear MPC of the active shoe (docs/ACTIVE_SHOE.md); the same weights define the
    comparison's cost and the clairvoyant bound."""

    horizon: int = spec(low=1, high=200, default=20, doc="prediction steps")
    prediction_step_s: float = spec("s", low=0, high=1.0, default=0.0,
                                    doc="prediction step (0: the controller sample time); "
                                        "longer = move blocking, a longer horizon in time")
    floor_acceleration_weight: float = spec("s^4/m^2", low=0, high=1e12, default=1e3,
                                            doc="weight of each floor acceleration (x, y) squared")
    displacement_weight: float = spec("1/m^2", low=0, high=1e14, default=1e8,
                                      doc="weight of each car displacement (x, y) squared")
    force_weight: float = spec("1/N^2", low=0, high=1e6, default=1e-4,
                               doc="weight of each motor force squared (displacement preset)")
    cost: str = spec(choices=tuple(COST_PRESETS), default="displacement",
                     doc="cost preset of the MPC: 'displacement' (the weights above) or "
                         "'comfort' (Wd-weighted floor acceleration, the A95 signal, and "
                         "comfort_force_scale_N)")
    comfort_force_scale_N: float = spec("N", low=0, low_open=True, high=1e7, default=1.0e4,
                                        doc="comfort preset: the motor force that costs as "
                                            "much as 1 m/s^2 (102 mg) of Wd-weighted floor "
                                            "acceleration")
    comfort_stroke_weight: float = spec("1/m^2", low=0, high=1e12, default=1e4,
                                        doc="comfort preset: weight of each shoe's stroke "
                                            "(car-to-roller travel, x and y) squared: keeps "
                                            "the suspension a spring (an acceleration-only "
                                            "cost softens it to a barely controlled ~0.5 Hz "
                                            "mode that a 3 % mass error destabilises; 1e4 "
                                            "keeps the nominal design stable over the whole "
                                            "load envelope)")
    comfort_stroke_penalty: float = spec("1/m", low=0, high=1e12, default=1e4,
                                         doc="comfort preset: exact (L1) penalty on stroke "
                                             "beyond actuator.stroke_limit_m, in the comfort "
                                             "cost's units (1e4: 1 mm of excess for 1 s costs "
                                             "as much as a 3 m/s^2 weighted ride for 1 s)")
    stroke_penalty: float = spec("1/m", low=0, high=1e12, default=1e6,
                                 doc="exact (L1) penalty on stroke beyond actuator.stroke_limit_m")
    stroke_check_steps: int = spec(low=1, high=200, default=4,
                                   doc="prediction steps at which the soft stroke limit is imposed")
    force_rate_limit_N_s: float = spec("N/s", low=0, high=1e9, default=0.0,
                                       doc="hard limit on the force rate (0: none)")
    solver: str = spec(choices=QP_SOLVERS, default="daqp",
                       doc="QP solver: 'daqp' (DAQP's own interface, workspace set up once), "
                           "or through CasADi's conic interface: 'daqp_casadi', 'qpoases', "
                           "'osqp', 'hpipm' (sparse form)")
    estimator: str = spec(choices=MPC_ESTIMATORS, default="kalman",
                          doc="state from the car's sensors (Kalman filter) or the full state "
                              "(for mpc_controller; compare runs both)")
    disturbance_model: bool = spec(default=True,
                                   doc="the filter estimates the rail offsets and the MPC "
                                       "predicts with them")
    rail_time_constant_s: float = spec("s", low=0, low_open=True, high=1e4, default=0.01,
                                       doc="leak of the filter's rail states (with "
                                           "rail_step_m: how persistent a rail offset the "
                                           "filter may believe in; docs/ACTIVE_SHOE.md, "
                                           "'Robust filter')")
    rail_step_m: float = spec("m", low=0, low_open=True, high=0.1, default=1e-6,
                              doc="filter's rail process noise per sample (the default pair "
                                  "keeps every filter-based controller stable with ke/ce "
                                  "+/-25 % off the model; 1 s and 2e-4 m estimate rail "
                                  "offsets well but go unstable with a 1 % spring error)")
    preview_source: str = spec(choices=("kinematic", "filter"), default="kinematic",
                               doc="comfort MPC with rail preview (compare's opt-in "
                                   "mpc_comfort_preview): where the rails ahead come from; "
                                   "'kinematic': each shoe's accelerometer and gap sensor "
                                   "and the roller's equation, no filter state (rides every "
                                   "ke/ce +/-25 % corner of the bundled 6/10/18 m/s rides); "
                                   "'filter': the persistent-rail Kalman filter and "
                                   "fixed-lag smoother, washed out at preview_washout_hz "
                                   "(docs/ACTIVE_SHOE.md, 'Rail preview')")
    preview_highpass_hz: float = spec("Hz", low=0, low_open=True, high=10, default=0.3,
                                      doc="kinematic rail preview: corner of the third-order "
                                          "high-pass that removes the drift of the "
                                          "accelerometers' double integration (the car "
                                          "follows the rail below its ~1 Hz modes anyway)")
    preview_washout_hz: float = spec("Hz", low=0, high=100, default=2.0,
                                     doc="rail preview from the filter (preview_source = "
                                         "'filter'): corner of the washout of its "
                                         "rails ahead (the preview filter mistakes a "
                                         "spring-rate error for rail at low frequency; the "
                                         "car follows the rail there anyway); 2 Hz rides "
                                         "the ke/ce +/-25 % corners of the bundled 6, 10 and "
                                         "18 m/s rides, 1 Hz fails at 6 m/s, 0 (none) at "
                                         "every speed (docs/ACTIVE_SHOE.md, 'Rail preview')")


@dataclass(frozen=True)
class RailMapSpec:
    """Comfort MPC with a rail map (compare's opt-in ``mpc_comfort_map``,
    :mod:`elevdesign.control.rail_map`): a survey run maps the rails, every ride reads the
    map at the car's position."""

    preview_s: float = spec("s", low=0.01, high=5.0, default=1.2,
                            doc="how far ahead the MPC reads the map (its rail preview; the "
                                "per-step cost grows with it): on the bundled ride_18 at 0 kg "
                                "the surveyed map read 0.6 / 1.2 / 2.0 s ahead rides 1.23 / "
                                "1.07 / 1.03x the comfort bound's A95 in x")
    survey_load_fraction: float = spec(low=0, high=1, default=0.0,
                                       doc="load of the survey run, as a fraction of the "
                                           "envelope (0: load.min_kg, a commissioning run "
                                           "with the car empty); motors off")
    position_error_m: float = spec("m", low=-1.0, high=1.0, default=0.005,
                                   doc="constant error of the car's position reading between "
                                       "the survey and the ride (the map is read at v t + "
                                       "this); an assumption: absolute hoistway position "
                                       "systems read to about a millimetre")
    highpass_hz: float = spec("Hz", low=0, low_open=True, high=10, default=0.1,
                              doc="the reconstruction's high-pass corner (third order, applied "
                                  "forwards and backwards: the double integration's drift and "
                                  "the accelerometers' bias); the map keeps no rail below it")
    lowpass_hz: float = spec("Hz", low=0, low_open=True, high=200, default=20.0,
                             doc="the reconstruction's low-pass corner (second-order "
                                 "Butterworth, forwards and backwards: the sensor noise)")
    survey_seed: int = spec(low=0, high=2**32 - 1, default=1,
                            doc="seed of the survey run's sensor noise and bias (must differ "
                                "from sensors.seed: the survey is another trip)")


@dataclass(frozen=True)
class ControlSpec:
    """Controller settings."""

    pd: PDSpec = PDSpec()
    skyhook: SkyhookSpec = SkyhookSpec()
    mpc: MPCSpec = MPCSpec()
    rail_map: RailMapSpec = RailMapSpec()


@dataclass(frozen=True)
class CompareSpec:
    """Controller comparison settings (``elevdesign compare``)."""

    scenarios: tuple[str, ...] = spec(default=("pulse_xy", "pulse_xy_shoe4", "step_xy",
                                               "ride_10"),
                                      doc="scenarios compared (names in this file)")
    load_fractions: tuple[float, ...] = spec(low=0, high=1, default=(0.0, 0.5, 1.0),
                                             doc="loads, as fractions of the envelope "
                                                 "(0: load.min_kg, 1: load.rated_kg)")
    duration_s: float = spec("s", low=0, low_open=True, high=600, default=4.0,
                             doc="length of each compared run (the clairvoyant QP grows with it)")
    robustness_loads: int = spec(low=2, high=201, default=21,
                                 doc="loads (empty to rated) of the sampled-loop robustness "
                                     "table")
    robustness_tolerance: float = spec(low=0, high=0.9, default=0.25,
                                       doc="ke and ce tolerance of the robustness table's "
                                           "corners (every shoe scaled by 1 +/- this)")


@dataclass(frozen=True)
class PlacementSpec:
    """Actuator placement and count study (``elevdesign placement``): the comfort MPC and the
    comfort bound with motors at other shoes and other force limits, on the ride protocol."""

    configurations: tuple[str, ...] = spec(item_choices=tuple(PLACEMENTS),
                                           default=("shoe1", "shoe2", "shoe3", "shoe4", "top",
                                                    "all"),
                                           doc="where the motors are: shoe1-shoe4 (one "
                                               "active shoe), top (1, 3), bottom (2, 4), all; "
                                               "each acts in [actuator] axes")
    force_limits_N: tuple[float, ...] = spec("N", low=0, low_open=True, high=1e5,
                                             default=(150.0, 300.0, 600.0),
                                             doc="force limit of every motor, swept")
    load_fractions: tuple[float, ...] = spec(low=0, high=1, default=(0.0, 1.0),
                                             doc="loads, as fractions of the envelope")
    scenario: str = spec(default="ride_10", doc="the ride (a ride scenario of this file)")
    controller: str = spec(choices=tuple(PLACEMENT_CONTROLLERS), default="comfort_mpc",
                           doc="the controller of every placement: 'comfort_mpc' (built at "
                               "the nominal load, what the car's sensors know on the trip) "
                               "or 'comfort_mpc_map' (with a rail map surveyed on an earlier "
                               "run, designed at each weighed load: [control.rail_map])")


@dataclass(frozen=True)
class RideEvaluationSpec:
    """The one ride-evaluation protocol (``reproduce``, ``compare``): every ride figure is a
    statistic over ``realisations`` full-length runs, each a fresh rail of the scenario's
    spectrum (seeds ``seed, seed + 1, ...`` of the scenario), reported as mean, spread and
    worst."""

    duration_s: float = spec("s", low=30, high=3600, default=30.0,
                             doc="length of every ride run (at least 30 s: an A95 over a few "
                                 "seconds of one rail is not a statistic)")
    realisations: int = spec(low=2, high=100, default=5,
                             doc="rail realisations per ride, controller and load (seeds "
                                 "scenario.seed + 0, 1, ...)")


@dataclass(frozen=True)
class MonteCarloSpec:
    """Fleet Monte Carlo study (``elevdesign montecarlo``, docs/MONTECARLO.md).

    Every sample is one installation on one trip: its own rails (a fresh realisation of the
    ride scenario's spectrum, with its own straightness level, joint steps and static
    misalignment), its own shoes (spring, damper and roller tyre within manufacturing
    tolerance), its own passenger load and load position, speed, sensor noise and motor
    derating. The spreads are **assumptions** (docs/DEFAULTS.md names the reasoning); set them
    from your own rail surveys and suppliers' tolerances.
    """

    scenario: str = spec(default="ride_10", doc="ride scenario at the population's centre "
                                                "(its spectrum, joints and rated speed)")
    duration_s: float = spec("s", low=1, high=600, default=30.0,
                             doc="length of every ride (full-length runs at the problem's dt_s)")
    samples: int = spec(low=1, high=10_000_000, default=1000,
                        doc="samples when --samples is not given")
    seed: int = spec(low=0, high=2**32 - 1, default=0,
                     doc="seed of the study (sample i draws from (seed, i) only)")
    chunk_size: int = spec(low=1, high=100_000, default=50,
                           doc="samples per task and per results file")
    comfort_threshold_mg: float = spec("mg", low=0, low_open=True, high=1000, default=10.0,
                                       doc="A95 comfort threshold per axis (exceedance "
                                           "probability reported)")
    confidence: float = spec(low=0.5, high=0.999, default=0.95,
                             doc="level of every confidence interval")
    bootstrap_resamples: int = spec(low=100, high=100_000, default=2000,
                                    doc="bootstrap resamples of the percentile intervals")
    psd_level_log_sigma: float = spec(low=0, high=3, default=0.5,
                                      doc="installation-to-installation spread of the rail PSD "
                                          "level: log-normal, median the scenario's, this "
                                          "standard deviation of ln")
    joint_offset_log_sigma: float = spec(low=0, high=3, default=0.5,
                                         doc="spread of the joint-step RMS: log-normal, median "
                                             "the scenario's, this standard deviation of ln")
    misalignment_rms_m: float = spec("m", low=0, high=0.01, default=5e-4,
                                     doc="static offset of each rail in x and y (normal, this "
                                         "standard deviation): installation misalignment")
    load_distribution: str = spec(choices=("uniform", "triangular"), default="uniform",
                                  doc="passenger load over the envelope load.min_kg .. "
                                      "load.rated_kg")
    load_mode_fraction: float = spec(low=0, high=1, default=0.25,
                                     doc="mode of the triangular load, as a fraction of the "
                                         "envelope")
    load_offset_sigma_fraction: float = spec(low=0, high=0.125, default=1 / 24,
                                             doc="load centroid offset: normal, this fraction of "
                                                 "the floor width (x) and depth (y), clipped at "
                                                 "1/8 (EN 81-50's three-quarter floor)")
    speed_min_fraction: float = spec(low=0.05, high=1, default=1.0,
                                     doc="speed uniform between this fraction of the scenario's "
                                         "speed and that speed (1: every trip at rated speed)")
    ke_tolerance: float = spec(low=0, high=0.5, default=0.10,
                               doc="each shoe spring (per shoe and axis) uniform within +/- this "
                                   "fraction of its nominal value")
    ce_tolerance: float = spec(low=0, high=0.5, default=0.20,
                               doc="each shoe damper uniform within +/- this fraction")
    kr_tolerance: float = spec(low=0, high=0.5, default=0.15,
                               doc="each roller tyre stiffness uniform within +/- this fraction "
                                   "(hardness tolerance and temperature)")
    sensor_noise_scale_max: float = spec(low=0, high=10, default=1.0,
                                         doc="each sample's sensor noise: [sensors] levels times "
                                             "a factor uniform in 0 .. this")
    force_derating: float = spec(low=0, high=0.9, default=0.10,
                                 doc="motor force limit uniform between (1 - this) and 1 times "
                                     "actuator.force_limit_N (supply voltage, temperature)")


@dataclass(frozen=True)
class PulseScenario:
    """Rail-displacement pulse at one or more shoes."""

    kind: str = spec(choices=("pulse",), doc="scenario kind")
    shape: str = spec(choices=("rectangular", "half_sine"), doc="pulse shape")
    axis: str = spec(choices=_AXIS, doc="axis (or both) the rail moves in")
    shoes: tuple[int, ...] = spec(item_choices=_SHOE_IDS, doc="excited shoes (1-4)")
    amplitude_m: float = spec("m", low=-0.1, high=0.1, doc="rail displacement amplitude")
    start_s: float = spec("s", low=0, doc="start time")
    duration_s: float = spec("s", low=0, low_open=True, high=100, doc="pulse duration")


@dataclass(frozen=True)
class StepScenario:
    """Rail-displacement step at one or more shoes."""

    kind: str = spec(choices=("step",), doc="scenario kind")
    axis: str = spec(choices=_AXIS, doc="axis (or both) the rail moves in")
    shoes: tuple[int, ...] = spec(item_choices=_SHOE_IDS, doc="excited shoes (1-4)")
    amplitude_m: float = spec("m", low=-0.1, high=0.1, doc="rail step height")
    start_s: float = spec("s", low=0, doc="step time")


@dataclass(frozen=True)
class RideScenario:
    """A run along rails with random irregularity and joint steps.

    Left and right rails, each in x and y, are independent random profiles with the
    one-sided spatial PSD ``S(n) = psd_level_m3 * (n / psd_reference_cycles_per_m)
    ** -psd_exponent`` for ``1/max_wavelength_m <= n <= 1/min_wavelength_m``
    (n in cycles/m, S in m^2/(cycle/m) = m^3), plus a random offset per rail section
    (normal, RMS ``joint_offset_rms_m``), i.e. steps at the joints. The bottom shoes
    see the top shoes' profile delayed by (a + b) / speed.
    """

    kind: str = spec(choices=("ride",), doc="scenario kind")
    speed_m_s: float = spec("m/s", low=0, high=30, low_open=True, doc="running speed")
    seed: int = spec(low=0, high=2**32 - 1, doc="seed of the random profile")
    psd_level_m3: float = spec("m^3", low=0, high=1e-3,
                               doc="rail-profile PSD at the reference spatial frequency")
    psd_reference_cycles_per_m: float = spec("1/m", low=0, low_open=True, high=100,
                                             doc="reference spatial frequency of the PSD")
    psd_exponent: float = spec(low=0, high=6, doc="power-law exponent of the PSD")
    min_wavelength_m: float = spec("m", low=0, low_open=True, high=1e3,
                                   doc="shortest wavelength in the profile")
    max_wavelength_m: float = spec("m", low=0, low_open=True, high=1e4,
                                   doc="longest wavelength in the profile")
    section_length_m: float = spec("m", low=0, low_open=True, high=100,
                                   doc="rail section length (joint spacing)")
    joint_offset_rms_m: float = spec("m", low=0, high=0.01,
                                     doc="RMS offset of each rail section (joint steps)")


@dataclass(frozen=True)
class CounterweightPassScenario:
    """The aerodynamic pulse of the car passing its counterweight (dynamic; a body load,
    not a rail displacement).

    The counterweight runs at the car's speed in the opposite direction (any roping ratio),
    so it sweeps past the car's facing wall at ``2 v``. Model (an **assumption**, see
    docs/DEFAULTS.md): a uniform pressure difference ``pressure_coefficient * 1/2 rho (2 v)^2``
    over the overlap of the counterweight's face (``face_width_m`` x
    ``counterweight_length_m``) and the car's wall (``car_face_height_m`` from
    ``car_face_bottom_above_floor_m``), pulling the car towards the counterweight side (a
    negative coefficient pushes). The force grows while the counterweight enters, holds
    while the shorter face is covered, and falls while it leaves: a trapezoid of duration
    ``(car_face_height_m + counterweight_length_m) / (2 v)``; its line of action is the
    centre of the overlap, so it also pitches or tilts the car. At ``start_s`` the
    counterweight's lower end is level with the top of the car's face.
    """

    kind: str = spec(choices=("counterweight_pass",), doc="scenario kind")
    speed_m_s: float = spec("m/s", low=0, high=30, low_open=True, doc="car speed")
    counterweight_side: str = spec(choices=("+x", "-x", "+y", "-y"),
                                   doc="side of the car the counterweight runs on")
    counterweight_length_m: float = spec("m", low=0, low_open=True, high=20,
                                         doc="height of the counterweight (frame and weights)")
    face_width_m: float = spec("m", low=0, low_open=True, high=5,
                               doc="width of the counterweight's face towards the car")
    car_face_height_m: float = spec("m", low=0, low_open=True, high=20,
                                    doc="height of the car's wall facing the counterweight")
    pressure_coefficient: float = spec(low=-5, high=5,
                                       doc="pressure difference / (1/2 rho (2 v)^2), positive "
                                           "towards the counterweight")
    start_s: float = spec("s", low=0, doc="time the counterweight reaches the car's face")
    car_face_bottom_above_floor_m: float = spec("m", low=-10, high=10, default=0.0,
                                                doc="bottom of that wall above the car floor")
    air_density_kg_m3: float = spec("kg/m^3", low=0, low_open=True, high=5, default=1.2,
                                    doc="air density")

    @property
    def duration_s(self) -> float:
        """Length of the pulse, s."""
        return (self.car_face_height_m + self.counterweight_length_m) / (2 * self.speed_m_s)

    @property
    def peak_force_N(self) -> float:
        """Largest force (the shorter face fully covered), N."""
        dp = self.pressure_coefficient * 0.5 * self.air_density_kg_m3 * (2 * self.speed_m_s) ** 2
        return dp * self.face_width_m * min(self.car_face_height_m, self.counterweight_length_m)


@dataclass(frozen=True)
class EccentricLoadCase:
    """Quasi-static: the load placed off the floor centre (the car hangs tilted until the
    shoes and the hitch balance the moment). EN 81-50's guide-rail load cases are commonly
    stated with the rated load over three quarters of the floor: its centroid at 1/8 of the
    floor width or depth from the centre (docs/DEFAULTS.md)."""

    kind: str = spec(choices=("eccentric_load",), doc="scenario kind")
    offset_x_m: float = spec("m", low=-5, high=5, doc="load centroid offset from the floor "
                                                       "centre, x")
    offset_y_m: float = spec("m", low=-5, high=5, doc="load centroid offset from the floor "
                                                       "centre, y")
    load_fraction: float = spec(low=0, high=1.25, default=1.0,
                                doc="load as a fraction of load.rated_kg")


@dataclass(frozen=True)
class SillLoadCase:
    """Quasi-static: a vertical force on the door sill while loading or unloading (0.4 g x
    rated load for passenger lifts, as EN 81-20 is commonly stated; docs/DEFAULTS.md), at
    every load of the envelope."""

    kind: str = spec(choices=("sill_load",), doc="scenario kind")
    sill_y_m: float = spec("m", low=-5, high=5,
                           doc="the sill edge: y from the floor centre (the door side)")
    force_fraction: float = spec(low=0, high=2, default=0.4,
                                 doc="downward force on the sill, fraction of the rated "
                                     "load's weight (load.rated_kg x g)")
    sill_x_m: float = spec("m", low=-5, high=5, default=0.0,
                           doc="where the force acts along the sill: x from the floor centre")


@dataclass(frozen=True)
class RailOffsetCase:
    """Quasi-static: a steady rail misalignment at some shoes (rails not plumb or a joint
    offset met at standstill), at every load of the envelope."""

    kind: str = spec(choices=("rail_offset",), doc="scenario kind")
    axis: str = spec(choices=_AXIS, doc="axis (or both) of the offset")
    shoes: tuple[int, ...] = spec(item_choices=_SHOE_IDS, doc="shoes whose rail is offset (1-4)")
    offset_m: float = spec("m", low=-0.05, high=0.05, doc="rail offset")


@dataclass(frozen=True)
class SteadyForceCase:
    """Quasi-static: a steady lateral force on the car (e.g. the aerodynamic side force of
    running at speed in an asymmetric shaft), at every load of the envelope."""

    kind: str = spec(choices=("steady_force",), doc="scenario kind")
    height_above_floor_m: float = spec("m", low=-10, high=20,
                                       doc="height of its line of action above the car floor "
                                           "(centre of pressure)")
    force_x_N: float = spec("N", low=-1e5, high=1e5, default=0.0, doc="force, x")
    force_y_N: float = spec("N", low=-1e5, high=1e5, default=0.0, doc="force, y")


StaticCase = EccentricLoadCase | SillLoadCase | RailOffsetCase | SteadyForceCase
Scenario = (PulseScenario | StepScenario | RideScenario | CounterweightPassScenario
            | StaticCase)
SCENARIO_KINDS: dict[str, type] = {"pulse": PulseScenario, "step": StepScenario,
                                   "ride": RideScenario,
                                   "counterweight_pass": CounterweightPassScenario,
                                   "eccentric_load": EccentricLoadCase,
                                   "sill_load": SillLoadCase, "rail_offset": RailOffsetCase,
                                   "steady_force": SteadyForceCase}
#: the quasi-static scenario kinds (``elevdesign static``; not simulated in time)
STATIC_KINDS: tuple[type, ...] = (EccentricLoadCase, SillLoadCase, RailOffsetCase,
                                  SteadyForceCase)


@dataclass(frozen=True)
class Problem:
    """A validated problem file.

    Attributes
    ----------
    name : str
        Short name of the study.
    car, shoes, load, simulation
        See :class:`CarSpec`, :class:`ShoeSpec`, :class:`LoadSpec`, :class:`SimulationSpec`.
    scenarios : dict of str to Scenario
        Named excitation scenarios.
    description : str
        Free text.
    source : str
        The file the problem was read from (``"<string>"`` if parsed from text).
    """

    name: str
    car: CarSpec
    shoes: ShoeSpec
    load: LoadSpec
    simulation: SimulationSpec
    scenarios: Mapping[str, Scenario]
    actuator: ActuatorSpec = ActuatorSpec()
    suspension: SuspensionSpec = SuspensionSpec()
    sensors: SensorSpec = SensorSpec()
    control: ControlSpec = ControlSpec()
    design: DesignSpec = DesignSpec()
    compare: CompareSpec = CompareSpec()
    ride_evaluation: RideEvaluationSpec = RideEvaluationSpec()
    placement: PlacementSpec = PlacementSpec()
    montecarlo: MonteCarloSpec = MonteCarloSpec()
    description: str = ""
    source: str = "<string>"

    def scenario(self, name: str) -> Scenario:
        """The scenario called ``name``; :class:`ProblemError` listing the choices if absent.

        Parameters
        ----------
        name : str
            Scenario name, a key of ``scenarios``.
        """
        if name not in self.scenarios:
            raise ProblemError(self.source, f"scenarios.{name}",
                               f"no such scenario; the file defines: {', '.join(self.scenarios)}")
        return self.scenarios[name]

    def preview_delay_s(self, name: str) -> float:
        """Time between the top and the bottom shoes meeting the same rail point on ride
        scenario ``name``, ``(a + b) / v``, s.

        Parameters
        ----------
        name : str
            A ride scenario of the file (one with a speed).
        """
        sc = self.scenario(name)
        speed = getattr(sc, "speed_m_s", None)
        if speed is None:
            raise ProblemError(self.source, f"scenarios.{name}.kind",
                               f"value {sc.kind!r}: only a ride scenario has a speed, so a "
                               "delay between the top and the bottom shoes")
        return self.car.shoe_spacing_m / float(speed)


#: loads above the rated load are allowed up to this factor (static overload tests use 1.25)
OVERLOAD_FACTOR = 1.25


def resolve_load(problem: Problem, load_kg: float | None) -> float:
    """The load a job uses: ``load_kg`` if given (checked), else ``load.nominal_kg``.

    Parameters
    ----------
    problem : Problem
        Its load envelope bounds the value.
    load_kg : float or None
        Requested passenger load, kg (None: the problem's nominal load).

    Returns
    -------
    float
        The load, kg.

    Raises
    ------
    ModelError
        If ``load_kg`` is not within 0 .. ``OVERLOAD_FACTOR`` x the rated load.
    """
    if load_kg is None:
        return problem.load.nominal_kg
    limit = OVERLOAD_FACTOR * problem.load.rated_kg
    if not (0.0 <= load_kg <= limit):
        raise ModelError(f"--load {load_kg!r} (passenger load, kg): allowed 0 <= load <= {limit:g} kg "
                         f"({OVERLOAD_FACTOR:g} x the rated load {problem.load.rated_kg:g} kg "
                         f"of {problem.source})")
    return float(load_kg)
