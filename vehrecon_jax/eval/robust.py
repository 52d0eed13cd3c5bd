"""Robust summaries of error samples: the median and the median absolute deviation.

Paper, "Evaluation criteria": ``sigma_MAD = k * median(|d_i - eps_Med|)`` with
``eps_Med = median(d_i)`` and ``k = 1.4826`` (Hampel 1986), which makes sigma_MAD a consistent
estimate of the standard deviation for normally distributed samples. The median of an even
number of samples is the mean of the two middle ones (NumPy's convention).
"""

from __future__ import annotations

import numpy as np

#: Hampel's consistency factor, 1 / Phi^-1(3/4).
MAD_K = 1.4826


def median(values) -> float | None:
    """Median of the samples; None for an empty sample."""
    values = np.asarray(values, dtype=np.float64).ravel()
    return None if values.size == 0 else float(np.median(values))


def median_absolute_deviation(values, k: float = MAD_K) -> float | None:
    """``k * median(|d - median(d)|)``; None for an empty sample."""
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size == 0:
        return None
    return float(k * np.median(np.abs(values - np.median(values))))


def percent_below(values, threshold: float) -> float | None:
    """Percentage of samples strictly smaller than ``threshold``; None for an empty sample."""
    values = np.asarray(values, dtype=np.float64).ravel()
    return None if values.size == 0 else float(100.0 * np.mean(values < threshold))
