"""Planar bicycle vehicle: truth steering toward waypoints, motion model and Jacobians.

Pose convention: [x_m, y_m, phi_rad] in the world frame, phi measured from +x.
Every function broadcasts over leading axes, so one call moves all particles.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from camsensor.core.slam.angles import wrap_angle

from ..typing_aliases import FloatArray

__all__ = ["motion_jacobians", "move", "steer_toward_waypoint"]


def move(pose: npt.ArrayLike, speed_mps: float, steer_rad: float, wheelbase_m: float, dt_s: float) -> FloatArray:
    """Bicycle model, one control step: pose (..., 3) -> (..., 3).

    phi advances by V dt sin(G) / WHEELBASE (not sin(G / WHEELBASE), a known port bug).
    """
    pose = np.asarray(pose, dtype=float)
    dist_m = speed_mps * dt_s
    heading = steer_rad + pose[..., 2]
    return np.stack(
        [
            pose[..., 0] + dist_m * np.cos(heading),
            pose[..., 1] + dist_m * np.sin(heading),
            wrap_angle(pose[..., 2] + dist_m * math.sin(steer_rad) / wheelbase_m),
        ],
        axis=-1,
    )


def motion_jacobians(pose: npt.ArrayLike, speed_mps: float, steer_rad: float, wheelbase_m: float,
                     dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Jacobians of `move`: G_pose (..., 3, 3) wrt the pose, G_u (..., 3, 2) wrt [speed, steer]."""
    pose = np.asarray(pose, dtype=float)
    heading = steer_rad + pose[..., 2]
    c, s = np.cos(heading), np.sin(heading)
    shape = pose.shape[:-1]
    G_pose = np.zeros(shape + (3, 3))
    G_pose[..., 0, 0] = 1.0
    G_pose[..., 1, 1] = 1.0
    G_pose[..., 2, 2] = 1.0
    G_pose[..., 0, 2] = -speed_mps * dt_s * s
    G_pose[..., 1, 2] = speed_mps * dt_s * c
    G_u = np.zeros(shape + (3, 2))
    G_u[..., 0, 0] = dt_s * c
    G_u[..., 0, 1] = -speed_mps * dt_s * s
    G_u[..., 1, 0] = dt_s * s
    G_u[..., 1, 1] = speed_mps * dt_s * c
    G_u[..., 2, 0] = dt_s * math.sin(steer_rad) / wheelbase_m
    G_u[..., 2, 1] = speed_mps * dt_s * math.cos(steer_rad) / wheelbase_m
    return G_pose, G_u


def steer_toward_waypoint(
    pose: FloatArray, waypoints_m: FloatArray, i_waypoint: int, steer_rad: float,
    at_waypoint_m: float, max_steer_rate_radps: float, max_steer_rad: float, dt_s: float,
) -> tuple[float, int]:
    """The truth controller: returns (new steer angle, waypoint index); index -1 when the lap is done.

    Turn toward the current waypoint, the change clipped by rate * dt and the angle by
    the steering limit; switch to the next waypoint within `at_waypoint_m`.
    """
    x, y, phi = float(pose[0]), float(pose[1]), float(pose[2])
    wx, wy = waypoints_m[i_waypoint]
    if (wx - x) ** 2 + (wy - y) ** 2 < at_waypoint_m ** 2:
        i_waypoint += 1
        if i_waypoint >= len(waypoints_m):
            return steer_rad, -1
        wx, wy = waypoints_m[i_waypoint]
    delta = float(wrap_angle(math.atan2(wy - y, wx - x) - phi - steer_rad))
    max_delta = max_steer_rate_radps * dt_s
    if abs(delta) > max_delta:
        delta = math.copysign(max_delta, delta)
    steer_rad += delta
    if abs(steer_rad) > max_steer_rad:
        steer_rad = math.copysign(max_steer_rad, steer_rad)
    return steer_rad, i_waypoint
