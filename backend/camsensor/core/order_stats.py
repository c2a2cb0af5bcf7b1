"""The median of a small array, as np.median computes it, without its first call's import of
numpy.ma (about 20 ms of CPU, a tenth of a VGA set's detection; np.median and np.percentile
check for masked arrays through it). Pure numpy.
"""

from __future__ import annotations

import numpy as np


def median(values) -> float:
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
