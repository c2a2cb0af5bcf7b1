"""The six scipy.special functions the statistics use, imported in one place.

scipy.special, not scipy.stats: the statistics need a handful of scalar functions, and importing
scipy.stats costs seconds per run (it builds its distributions' docstrings). scipy.special's own
package import is not free either (its array-API set-up imports numpy.f2py and numpy.testing),
but it is the plain, supported import.
"""

from __future__ import annotations

from scipy.special import chdtrc, gammaincinv, log_ndtr, ndtr, ndtri, stdtrit

__all__ = ["chdtrc", "gammaincinv", "log_ndtr", "ndtr", "ndtri", "stdtrit"]
