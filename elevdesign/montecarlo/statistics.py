"""Statistics of a Monte Carlo study, each with its confidence interval.

- means: Student-t interval;
- percentiles (P50, P95, P99; linear interpolation between order statistics): percentile
  bootstrap (resampling the samples with replacement, seeded);
- probabilities of exceeding a limit: Wilson score interval (good coverage down to a few
  events, unlike the normal approximation);
- the empirical CDF with its Dvoretzky-Kiefer-Wolfowitz band (simultaneous, distribution
  free);
- sensitivities: Spearman rank correlation of each drawn factor with a figure, with the
  Fieller-Hartley-Pearson interval (Fisher z, standard error sqrt(1.06 / (n - 3))).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import stats

__all__ = ["Estimate", "MetricSummary", "Exceedance", "Sensitivity", "MonteCarloSummary",
           "mean_interval", "bootstrap_percentile", "wilson_interval", "ecdf_band",
           "spearman_interval", "summarize"]

PERCENTILES = (50.0, 95.0, 99.0)


@dataclass(frozen=True)
class Estimate:
    """A value and its confidence interval ``[low, high]`` at ``confidence``."""

    value: float
    low: float
    high: float
    confidence: float
    method: str

    def to_dict(self) -> dict[str, float | str]:
        """Fields as a dict."""
        return asdict(self)


def mean_interval(x: np.ndarray, confidence: float) -> Estimate:
    """Sample mean with its Student-t interval.

    Parameters
    ----------
    x : numpy.ndarray
        Values.
    confidence : float
        Level, e.g. 0.95.
    """
    x = np.asarray(x, float)
    m = float(x.mean())
    if x.size < 2:
        return Estimate(m, float("nan"), float("nan"), confidence, "t")
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return Estimate(m, m - half, m + half, confidence, "t")


def bootstrap_percentile(x: np.ndarray, q: float, confidence: float, resamples: int,
                         rng: np.random.Generator, batch: int = 64) -> Estimate:
    """Percentile ``q`` of ``x`` with its percentile-bootstrap interval.

    Parameters
    ----------
    x : numpy.ndarray
        Values.
    q : float
        Percentile, 0-100.
    confidence : float
        Level.
    resamples : int
        Bootstrap resamples.
    rng : numpy.random.Generator
        Source of the resampling (seeded by the caller).
    batch : int
        Resamples drawn at once (memory: batch x n indices).
    """
    x = np.asarray(x, float)
    value = float(np.percentile(x, q))
    if x.size < 2:
        return Estimate(value, float("nan"), float("nan"), confidence, "bootstrap")
    boots = np.empty(resamples)
    for b0 in range(0, resamples, batch):
        b1 = min(resamples, b0 + batch)
        idx = rng.integers(0, x.size, (b1 - b0, x.size))
        boots[b0:b1] = np.percentile(x[idx], q, axis=1)
    lo, hi = np.percentile(boots, [50 * (1 - confidence), 50 * (1 + confidence)])
    return Estimate(value, float(lo), float(hi), confidence, f"bootstrap ({resamples})")


def wilson_interval(k: int, n: int, confidence: float) -> Estimate:
    """Probability ``k / n`` with its Wilson score interval.

    Parameters
    ----------
    k : int
        Events.
    n : int
        Trials (> 0).
    confidence : float
        Level.
    """
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    low = 0.0 if k == 0 else float(max(0.0, centre - half))     # exact ends (no round-off)
    high = 1.0 if k == n else float(min(1.0, centre + half))
    return Estimate(p, low, high, confidence, "Wilson")


def ecdf_band(x: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Empirical CDF of ``x`` and the half-width of its DKW confidence band.

    Parameters
    ----------
    x : numpy.ndarray
        Values.
    confidence : float
        Level of the simultaneous band.

    Returns
    -------
    tuple
        Sorted values, F at each (i / n), and the band's half-width
        ``sqrt(ln(2 / alpha) / (2 n))``.
    """
    v = np.sort(np.asarray(x, float))
    n = v.size
    return v, np.arange(1, n + 1) / n, float(np.sqrt(np.log(2 / (1 - confidence)) / (2 * n)))


def spearman_interval(a: np.ndarray, b: np.ndarray, confidence: float) -> Estimate | None:
    """Spearman's rank correlation of ``a`` and ``b`` and its Fisher-z interval; None when
    either does not vary.

    Parameters
    ----------
    a, b : numpy.ndarray
        Paired values.
    confidence : float
        Level.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 4 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    rho = float(stats.spearmanr(a, b).statistic)
    z = np.arctanh(np.clip(rho, -0.999999, 0.999999))
    half = float(stats.norm.ppf(0.5 + confidence / 2) * np.sqrt(1.06 / (a.size - 3)))
    return Estimate(rho, float(np.tanh(z - half)), float(np.tanh(z + half)), confidence,
                    "Spearman, Fisher z")


@dataclass(frozen=True)
class MetricSummary:
    """Distribution of one figure over the samples."""

    name: str
    mean: Estimate
    percentiles: dict[str, Estimate]
    minimum: float
    maximum: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"name": self.name, "mean": self.mean.to_dict(),
                "percentiles": {k: v.to_dict() for k, v in self.percentiles.items()},
                "minimum": self.minimum, "maximum": self.maximum}


@dataclass(frozen=True)
class Exceedance:
    """How often a figure exceeds a limit."""

    event: str
    metric: str
    limit: float
    count: int
    n: int
    probability: Estimate

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"event": self.event, "metric": self.metric, "limit": self.limit,
                "count": self.count, "n": self.n, "probability": self.probability.to_dict()}


@dataclass(frozen=True)
class Sensitivity:
    """Rank correlation of one drawn factor with one figure."""

    factor: str
    metric: str
    rho: Estimate

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"factor": self.factor, "metric": self.metric, "rho": self.rho.to_dict()}


@dataclass(frozen=True)
class MonteCarloSummary:
    """Every statistic of a study."""

    n_samples: int
    confidence: float
    metrics: list[MetricSummary]
    exceedances: list[Exceedance]
    sensitivities: list[Sensitivity]
    unvaried_factors: list[str] = field(default_factory=list)

    def metric(self, name: str) -> MetricSummary:
        """The summary of figure ``name``.

        Parameters
        ----------
        name : str
            A figure's column name, e.g. ``"a95_x_mg"``.
        """
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(name)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"n_samples": self.n_samples, "confidence": self.confidence,
                "metrics": [m.to_dict() for m in self.metrics],
                "exceedances": [e.to_dict() for e in self.exceedances],
                "sensitivities": [s.to_dict() for s in self.sensitivities],
                "unvaried_factors": self.unvaried_factors}


def summarize(columns: Mapping[str, np.ndarray], metrics: Sequence[str],
              limits: Sequence[tuple[str, str, float]], factors: Sequence[str],
              sensitivity_metrics: Sequence[str], confidence: float, resamples: int,
              seed: int) -> MonteCarloSummary:
    """Summarise a study's rows.

    Parameters
    ----------
    columns : mapping of str to numpy.ndarray
        One array per column, one value per sample.
    metrics : sequence of str
        Figures to summarise (mean, percentiles).
    limits : sequence of (str, str, float)
        ``(event description, metric, limit)``: the probability that ``metric > limit``;
        a metric of ``"max:a,b"`` takes the larger of columns a and b per sample.
    factors : sequence of str
        Drawn factors whose rank correlation with ``sensitivity_metrics`` is reported.
    sensitivity_metrics : sequence of str
        Figures the sensitivities are for.
    confidence : float
        Level of every interval.
    resamples : int
        Bootstrap resamples.
    seed : int
        Seed of the bootstrap.
    """
    rng = np.random.default_rng([int(seed), 0x5EED])
    n = len(next(iter(columns.values())))
    summaries = []
    for name in metrics:
        x = np.asarray(columns[name], float)
        pct = {f"P{q:g}": bootstrap_percentile(x, q, confidence, resamples, rng)
               for q in PERCENTILES}
        summaries.append(MetricSummary(name, mean_interval(x, confidence), pct,
                                       float(x.min()), float(x.max())))
    exceed = []
    for event, metric, limit in limits:
        if metric.startswith("max:"):
            x = np.max([np.asarray(columns[c], float) for c in metric[4:].split(",")], axis=0)
        else:
            x = np.asarray(columns[metric], float)
        k = int(np.count_nonzero(x > limit))
        exceed.append(Exceedance(event, metric, float(limit), k, n,
                                 wilson_interval(k, n, confidence)))
    sens, unvaried = [], []
    for factor in factors:
        if np.ptp(np.asarray(columns[factor], float)) == 0:
            unvaried.append(factor)
            continue
        for metric in sensitivity_metrics:
            est = spearman_interval(columns[factor], columns[metric], confidence)
            if est is not None:
                sens.append(Sensitivity(factor, metric, est))
    return MonteCarloSummary(n_samples=n, confidence=confidence, metrics=summaries,
                             exceedances=exceed, sensitivities=sens, unvaried_factors=unvaried)
