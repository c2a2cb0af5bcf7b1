"""The median and percentiles of an array, as np.median and np.percentile compute them, from one
np.partition: without their first call's import of numpy.ma (about 20 ms of CPU, a tenth of a VGA
set's detection; they check for masked arrays through it) and without their full sort (np.percentile
took 5 ms of a live frame's 30 for a board's 100k gradients, a partition 0.3). Pure numpy.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["median", "percentile"]


def median(values: npt.ArrayLike) -> float:
    """np.median of `values` (flattened): NaN when empty or when any value is NaN."""
    x = np.asarray(values, dtype=np.float64).ravel()
    n = x.size
    if n == 0 or np.isnan(x).any():
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, (k - 1, k))
    return float(0.5 * (part[k - 1] + part[k]))


def percentile(values: npt.ArrayLike, q: float) -> float:
    """np.percentile(values, q) (linear interpolation) of finite `values` (flattened, at least one)."""
    x = np.asarray(values).ravel()
    k = q / 100 * (x.size - 1)
    lo = int(k)
    hi = min(lo + 1, x.size - 1)
    part = np.partition(x, (lo, hi))
    return float(part[lo] + (k - lo) * (part[hi] - part[lo]))
