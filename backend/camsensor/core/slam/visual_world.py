"""The camera world of the `visual` experiment: the paper's map scaled to the camera's range.

The waypoint map of world.py is scaled by s = (the sensor model's valid upper range) / 30 m
(Table 1's sensor range), and with it every length of the vehicle (speed, wheelbase,
speed noise, waypoint radius); angles are unchanged. Pixel measurements are scale-free,
so the only thing the scale decides is which part of sigma(range) the run samples: the
whole valid range of the model. Landmarks are 3D: the map's 35 plus a fixed layout along
the route (seeded by `layout_seed`, the same for every seed), at heights within the
camera's vertical view.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from camsensor.core.slam.sensor_adapter import CameraNoiseModel
from camsensor.core.slam.stereo_camera import camera_point, in_view, project
from camsensor.core.slam.world import LANDMARKS_M, WAYPOINTS_M, WorldConfig, WorldRun, drive, true_path

__all__ = ["VisualConfig", "VisualRun", "landmark_layout", "scaled_world_config", "simulate_visual"]

TABLE1_RANGE_M = 30.0


@dataclass(frozen=True)
class VisualConfig:
    n_steps: int | None = 8225
    baseline_fraction: float = 1.0 / 30.0      # stereo baseline / max range (1 m at a 30 m range)
    height_fraction: float = 0.12              # landmark heights uniform in +-0.12 max range
    spacing_fraction: float = 0.1              # one extra landmark per max_range / 10 of route
    lateral_fraction: tuple[float, float] = (0.15, 0.6)   # its lateral offset range, alternating sides
    layout_seed: int = 1
    under_factor: float = 0.5                  # the under/over constants, times the constant mean sigma
    over_factor: float = 6.0


def scaled_world_config(model: CameraNoiseModel, vcfg: VisualConfig, base: WorldConfig | None = None) -> WorldConfig:
    base = base or WorldConfig()
    s = model.valid_range_m[1] / TABLE1_RANGE_M
    return replace(
        base, speed_mps=base.speed_mps * s, wheelbase_m=base.wheelbase_m * s,
        sigma_speed_mps=base.sigma_speed_mps * s, at_waypoint_m=base.at_waypoint_m * s,
        max_range_m=model.valid_range_m[1], n_steps=vcfg.n_steps,
        waypoints_m=tuple(map(tuple, WAYPOINTS_M * s)), landmarks_m=tuple(map(tuple, LANDMARKS_M * s)),
    )


def landmark_layout(world: WorldConfig, vcfg: VisualConfig) -> np.ndarray:
    """(L, 3) landmarks: the scaled map's 35 plus the route layout; deterministic."""
    rng = np.random.default_rng(vcfg.layout_seed)
    R = world.max_range_m
    _, path = true_path(replace(world, n_loops=1, n_steps=None))
    step_m = world.speed_mps * world.dt_control_s
    every = max(1, int(round(vcfg.spacing_fraction * R / step_m)))
    extra = []
    for j, k in enumerate(range(every, len(path), every)):
        x, y, phi = path[k]
        side = 1.0 if j % 2 == 0 else -1.0
        off = rng.uniform(*vcfg.lateral_fraction) * R * side
        ahead = rng.uniform(-0.2, 0.2) * R
        extra.append((x + ahead * np.cos(phi) - off * np.sin(phi), y + ahead * np.sin(phi) + off * np.cos(phi)))
    xy = np.vstack([np.asarray(world.landmarks_m), np.array(extra).reshape(-1, 2)])
    z = rng.uniform(-vcfg.height_fraction, vcfg.height_fraction, len(xy)) * R
    return np.column_stack([xy, z])


@dataclass
class VisualRun(WorldRun):
    # K arrays (n_j,) true camera-landmark distances; simulate_visual always gives it (the None
    # default is there only because a field without one cannot follow WorldRun's defaulted fields)
    obs_range_m: list[np.ndarray] = None  # type: ignore[assignment]


def simulate_visual(world: WorldConfig, landmarks_m: np.ndarray, model: CameraNoiseModel,
                    baseline_m: float, rng: np.random.Generator,
                    noise_px: Callable[[int, np.ndarray, np.ndarray], np.ndarray] | None = None) -> VisualRun:
    """Truth, odometry and stereo pixel observations with noise sd = sigma_px(true range), or
    noise_px(observation index, landmark ids, true ranges) when given (a front end's noise)."""
    true_pose, odometry, obs_step = drive(world, rng)
    obs_ids: list[np.ndarray] = []
    obs_z: list[np.ndarray] = []
    obs_r: list[np.ndarray] = []
    for k in obs_step:
        p, _, _ = camera_point(true_pose[k + 1], landmarks_m)
        ahead = p[:, 2] > 1e-9
        z = np.full((len(p), 3), np.nan)
        z[ahead], _ = project(p[ahead], model.fx, model.fy, model.cx, model.cy, baseline_m)
        ids = np.flatnonzero(ahead & in_view(np.nan_to_num(z, nan=-1.0), p, model, world.max_range_m))
        r = np.linalg.norm(p[ids], axis=1)
        sigma = model.sigma_px(r) if noise_px is None else noise_px(len(obs_ids), ids, r)
        noise = rng.standard_normal((len(ids), 3)) * sigma[:, None]
        obs_ids.append(ids)
        obs_z.append(z[ids] + noise)
        obs_r.append(r)
    return VisualRun(true_pose, odometry, obs_step, obs_ids, obs_z, landmarks_m, obs_range_m=obs_r)
