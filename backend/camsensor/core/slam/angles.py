"""Angle helpers shared by the SLAM simulators."""

from __future__ import annotations

from typing import Any, overload

import numpy as np

from ..typing_aliases import FloatArray

__all__ = ["wrap_angle"]


@overload
def wrap_angle(angle_rad: float) -> np.float64: ...
@overload
def wrap_angle(angle_rad: np.ndarray) -> FloatArray: ...


def wrap_angle(angle_rad: float | np.ndarray) -> Any:
    """Wrap angles to [-pi, pi) (the simulator's pi_to_pi); works on scalars and arrays."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi
