"""Angle helpers shared by the SLAM simulators."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle"]


def wrap_angle(angle_rad):
    """Wrap angles to [-pi, pi) (the simulator's pi_to_pi); works on scalars and arrays."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi
