"""Interval estimates across runs, as rliable reports them (Agarwal et al. 2021): IQM with bootstrap CIs."""

from __future__ import annotations

import numpy as np

from sb3_meta.common.checks import check_count, check_range

__all__ = ["bootstrap_ci", "interquartile_mean"]


def interquartile_mean(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """The mean of the middle 50% of ``values`` along ``axis`` (the runs): robust to an outlier seed, as rliable's IQM.

    Like rliable, it trims 25% on each side (``scipy.stats.trim_mean(values, 0.25)``): ``floor(n / 4)`` runs at each
    end, so with fewer than 4 runs nothing is trimmed and it is their mean.
    """
    values = np.sort(np.asarray(values, dtype=np.float64), axis=axis)
    n = values.shape[axis]
    cut = int(np.floor(0.25 * n))
    kept = np.take(values, np.arange(cut, n - cut), axis=axis)
    return kept.mean(axis=axis)


def bootstrap_ci(
    values: np.ndarray, n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of the IQM over the runs (axis 0) of ``values`` ``(runs, ...)``.

    rliable's stratified bootstrap resamples runs within each task; here every curve is one task, so the
    strata are the runs themselves. With a single run the interval collapses to the run.
    """
    check_count("n_resamples", n_resamples)
    check_range("confidence", confidence, 0.0, 1.0, low_open=True, high_open=True)
    values = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, values.shape[0], size=(n_resamples, values.shape[0]))
    estimates = np.stack([interquartile_mean(values[pick], axis=0) for pick in picks])
    tail = (1.0 - confidence) / 2 * 100
    return np.percentile(estimates, tail, axis=0), np.percentile(estimates, 100 - tail, axis=0)
