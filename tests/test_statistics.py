"""IQM and its bootstrap interval (rliable's estimates across runs)."""

import numpy as np
import pytest

from sb3_meta.common.statistics import bootstrap_ci, interquartile_mean


def test_iqm_matches_a_25_percent_trimmed_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    values = np.random.default_rng(0).normal(size=(12, 5))
    np.testing.assert_allclose(interquartile_mean(values), scipy_stats.trim_mean(values, 0.25, axis=0))
    assert interquartile_mean(np.array([1.0, 2.0, 3.0, 100.0])) == 2.5  # the outlier seed is trimmed


def test_bootstrap_interval_holds_the_iqm_and_shrinks_with_more_runs():
    rng = np.random.default_rng(1)
    few, many = rng.normal(size=(5, 3)), rng.normal(size=(200, 3))
    low, high = bootstrap_ci(few)
    assert np.all(low <= interquartile_mean(few)) and np.all(interquartile_mean(few) <= high)
    low_many, high_many = bootstrap_ci(many)
    assert np.all(high_many - low_many < high - low)
    single = bootstrap_ci(np.array([[2.0, 3.0]]))
    np.testing.assert_allclose(single, [[2.0, 3.0], [2.0, 3.0]])
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci(few, confidence=1.0)
