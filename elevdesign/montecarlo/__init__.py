"""Fleet Monte Carlo: a population of installations and trips drawn per sample, simulated in
chunks on Dask, stored as Parquet, summarised with confidence intervals (docs/MONTECARLO.md).
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "population": ['Population', 'population', 'draw_samples', 'DRAW_COLUMNS', 'FACTOR_COLUMNS'],
    "evaluate": ['evaluate_samples', 'metric_columns'],
    "store": ['StudyStore', 'StudyIdentity', 'StudyMismatchError', 'chunk_plan'],
    "runner": ['MonteCarloRun', 'run_montecarlo', 'problem_fingerprint'],
    "statistics": ['Estimate', 'MonteCarloSummary', 'summarize', 'wilson_interval',
                   'bootstrap_percentile', 'mean_interval', 'ecdf_band', 'spearman_interval'],
    "study": ['MonteCarloReport', 'montecarlo_study', 'summarize_run'],
})
