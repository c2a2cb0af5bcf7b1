"""core/order_stats.py against numpy itself (the oracle): the same numbers as np.median and
np.percentile, to the last bit for the median and within 1e-12 relative for the percentile of
doubles (the same interpolation, summed in another order); on float32 input (the capture frame's
gradients) numpy interpolates in float32, so there within float32's 1e-6."""

import numpy as np
import pytest

from camsensor.core.order_stats import median, percentile


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1000, 100_001])
def test_median_and_percentiles_equal_numpys(n):
    x = np.random.default_rng(n).normal(size=n) * 40
    assert median(x) == float(np.median(x))
    for q in (0, 5, 50, 90, 99.5, 100):
        assert percentile(x, q) == pytest.approx(float(np.percentile(x, q)), rel=1e-12, abs=1e-12), q
        x32 = x.astype(np.float32)
        assert percentile(x32, q) == pytest.approx(float(np.percentile(x32, q)), rel=1e-6, abs=1e-6), q


def test_median_of_nothing_or_nan_is_nan():
    assert np.isnan(median([])) and np.isnan(median([1.0, np.nan, 2.0]))
