"""elevdesign: horizontal vibration of high-speed elevator cars.

The public API, in the order data flows (problem file -> figure)::

    problem = load_problem("problems/paper.toml", ["shoes.ke_x=5e4"])
    plant = build_plant(problem, load_kg=800.0)          # numeric state space
    excitation = excitation_for(problem, "pulse_x")      # rail inputs over time
    result = simulate(plant, excitation)                 # exact ZOH, batched
    metrics = run_metrics(result)                        # max, IAE, RMS, settling, Wd/A95

The subpackages follow the same flow (docs/ARCHITECTURE.md): :mod:`.problem`, :mod:`.model`,
:mod:`.sim`, :mod:`.analysis`, :mod:`.control`, :mod:`.design`, :mod:`.certify`,
:mod:`.studies`, :mod:`.report`. Every name below is imported on first use, so
``import elevdesign`` loads no plotting library, no LMI solver and no optimiser.
"""

from ._lazy import lazy_exports

__version__ = "0.1.0"

__getattr__, __dir__, _exports = lazy_exports(__name__, {
    "model.car_model": ["FORCE_INPUTS", "OUTPUT_NAMES", "PARAMETER_NAMES", "RAIL_INPUTS",
                        "STATE_NAMES", "CarModel", "RotationSigns", "build_car_model"],
    "model.signals": ["Signal", "signal"],
    "model.actuator": ["ActuatorModel", "actuated_plant"],
    "model.discretize": ["DiscreteSystem", "discretize_zoh"],
    "model.load_model": ["MassProperties", "mass_properties"],
    "model.plant": ["Plant", "build_plant", "build_plants", "car_parameters"],
    "model.sensors": ["SensorModel"],
    "errors": ["ElevdesignError", "ModelError", "ProblemError", "SolverError"],
    "solver_stats": ["SolverStats"],
    "problem.specs": ["Problem"],
    "problem.loader": ["load_problem", "parse_problem"],
    "sim.excitation": ["Excitation", "excitation_for", "pulse", "ride", "step", "time_grid"],
    "sim.simulator": ["simulate"],
    "sim.closed_loop": ["simulate_closed_loop"],
    "sim.results": ["SimulationResult"],
    "analysis.metrics": ["RunMetrics", "SignalMetrics", "run_metrics", "signal_metrics"],
    "analysis.modal": ["Mode", "modal_analysis"],
    "analysis.ride_quality": ["RideQuality", "ride_quality", "wd_filter", "wd_gain"],
    "sim.controller": ["Controller"],
    "control.open_loop": ["PassiveController"],
    "control.laws": ["PDCompensationController", "SkyhookController"],
    "studies.single_runs": ["ModesReport", "ScenarioRun", "modes_report", "run_scenario"],
    "report.scenario": ["write_scenario_run"],
})
__all__ = [*_exports, "__version__"]
