"""Statistics of a campaign's rows: intervals that say how sure each figure is. Pure.

- :func:`bootstrap_interval`: a percentile bootstrap interval of a statistic
  (the mean, a percentile) over one controller set's flights;
- :func:`binomial_interval`: the exact (Clopper-Pearson) interval of a
  probability from k of n flights, for failures and for
  P(mass-change deviation > threshold);
- :func:`paired_differences`: per world, set A's figure minus set B's (the
  same sampled world flown by both), with a bootstrap interval of the mean
  difference and the share of worlds where A did better.

Every resample draws from a generator seeded by the campaign seed, so a
campaign's tables are reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy import stats as scipy_stats

#: Bootstrap resamples and the interval's level.
RESAMPLES = 2000
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A statistic and its interval (NaN when there is nothing to estimate)."""

    value: float
    low: float
    high: float
    n: int

    def text(self, scale: float = 1.0, digits: int = 2) -> str:
        """``value [low, high]`` times ``scale``, or ``-`` without data."""
        if self.n == 0 or not math.isfinite(self.value):
            return '-'
        return (f'{self.value * scale:.{digits}f} [{self.low * scale:.{digits}f}, '
                f'{self.high * scale:.{digits}f}]')


def bootstrap_interval(values: np.ndarray, statistic: Callable[[np.ndarray], float],
                       rng: np.random.Generator, resamples: int = RESAMPLES,
                       level: float = LEVEL) -> Estimate:
    """``statistic`` of the finite ``values`` with a percentile bootstrap interval."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    index = rng.integers(0, x.size, size=(resamples, x.size))
    resampled = np.apply_along_axis(statistic, 1, x[index])
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(resampled, [alpha, 1.0 - alpha])
    return Estimate(float(statistic(x)), float(low), float(high), int(x.size))


def binomial_interval(k: int, n: int, level: float = LEVEL) -> Estimate:
    """k of n, with the exact Clopper-Pearson interval of the probability."""
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    alpha = 1.0 - level
    low = 0.0 if k == 0 else float(scipy_stats.beta.ppf(alpha / 2.0, k, n - k + 1))
    high = 1.0 if k == n else float(scipy_stats.beta.ppf(1.0 - alpha / 2.0, k + 1, n - k))
    return Estimate(k / n, low, high, n)


@dataclass(frozen=True)
class PairedDifference:
    """Set A minus set B over the worlds both flew with a finite figure."""

    mean: Estimate
    a_better: float          # share of those worlds where A's figure is lower
    n: int


def paired_differences(a: np.ndarray, b: np.ndarray, rng: np.random.Generator
                       ) -> Optional[PairedDifference]:
    """``a - b`` per world (aligned arrays; lower is better), or None without a pair."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    both = np.isfinite(a) & np.isfinite(b)
    if not np.any(both):
        return None
    difference = a[both] - b[both]
    return PairedDifference(bootstrap_interval(difference, np.mean, rng),
                            float(np.mean(difference < 0.0)), int(both.sum()))


def percentile(q: float) -> Callable[[np.ndarray], float]:
    """The ``q``-th percentile as a statistic (linear interpolation)."""
    def statistic(x: np.ndarray) -> float:
        return float(np.percentile(x, q))
    statistic.__name__ = f'p{q:g}'
    return statistic
