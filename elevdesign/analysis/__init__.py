"""Analysis of results and plants: signal metrics, ISO 2631-1 Wd ride quality (A95), actuator
effort, modal analysis, quasi-static load cases (eccentric loads, sill loading, misalignment).
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "metrics": ['SignalMetrics', 'signal_metrics', 'RunMetrics', 'run_metrics'],
    "ride_quality": ['RideQuality', 'ride_quality', 'wd_filter', 'wd_filter_sections', 'wd_gain', 'wd_zpk'],
    "effort": ['MotorEffort', 'EffortMetrics', 'effort_metrics'],
    "modal": ['Mode', 'modal_analysis'],
    "static": ['StaticResult', 'StaticReport', 'static_response', 'static_load_cases'],
})
