"""elevdesign: horizontal vibration of high-speed elevator cars.

The public API, in the order data flows (problem file -> figure)::

    problem = load_problem("problems/paper.toml", ["shoes.ke_x=5e4"])
    plant = build_plant(problem, load_kg=800.0)          # numeric state space
    excitation = excitation_for(problem, "pulse_x")      # rail inputs over time
    result = simulate(plant, excitation)                 # exact ZOH, batched
    metrics = run_metrics(result)                        # max, IAE, RMS, settling, Wd/A95
"""

from .actuator import ActuatorModel, actuated_plant
from .car_model import (
                        FORCE_INPUTS,
                        OUTPUT_NAMES,
                        PARAMETER_NAMES,
                        RAIL_INPUTS,
                        STATE_NAMES,
                        CarModel,
                        RotationSigns,
                        build_car_model,
)
from .closed_loop import simulate_closed_loop
from .control_laws import PDCompensationController, SkyhookController
from .controllers import Controller, PassiveController
from .discretize import DiscreteSystem, discretize_zoh
from .errors import ElevdesignError, ModelError, ProblemError, SolverError
from .excitation import Excitation, excitation_for, pulse, ride, step, time_grid
from .jobs import ModesReport, ScenarioRun, modes_report, run_scenario, write_scenario_run
from .load_model import MassProperties, mass_properties
from .metrics import RunMetrics, SignalMetrics, run_metrics, signal_metrics
from .modal import Mode, modal_analysis
from .plant import Plant, build_plant, build_plants, car_parameters
from .problem import Problem, load_problem, parse_problem
from .results import SimulationResult
from .ride_quality import RideQuality, ride_quality, wd_filter, wd_gain
from .sensors import SensorModel
from .simulator import simulate

__version__ = "0.1.0"

__all__ = [
    "FORCE_INPUTS", "OUTPUT_NAMES", "PARAMETER_NAMES", "RAIL_INPUTS", "STATE_NAMES", "CarModel",
    "RotationSigns", "build_car_model", "Controller", "PassiveController", "DiscreteSystem",
    "discretize_zoh", "ElevdesignError", "ModelError", "ProblemError", "SolverError",
    "Excitation", "excitation_for", "pulse", "ride", "step", "time_grid", "ModesReport",
    "ScenarioRun", "modes_report", "run_scenario", "write_scenario_run", "MassProperties",
    "mass_properties", "RunMetrics", "SignalMetrics", "run_metrics", "signal_metrics", "Mode",
    "modal_analysis", "Plant", "build_plant", "build_plants", "car_parameters", "Problem",
    "load_problem", "parse_problem", "SimulationResult", "RideQuality", "ride_quality",
    "wd_filter", "wd_gain", "simulate", "simulate_closed_loop", "ActuatorModel", "actuated_plant",
    "SensorModel", "PDCompensationController", "SkyhookController", "__version__",
]
