"""The simulated world of the paper's sec. 2.2: map, truth configuration (Table 1), truth runs.

The map is the one Bailey & Nieto's FastSLAM simulator ships (example_webmap); the
configuration defaults are the paper's Table 1 (speed and steering noise raised from
the simulator's 0.3 m/s and 3 deg). The whole truth run (true poses, noisy odometry,
noisy observations) is drawn from one generator up front, so every filter setting of a
seed sees exactly the same world (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from camsensor.core.slam.range_bearing import observe, visible_mask
from camsensor.core.slam.vehicle import steer_toward_waypoint

__all__ = [
    "LANDMARKS_M", "WAYPOINTS_M", "WorldConfig", "WorldRun", "dead_reckoning", "drive", "simulate_world",
    "true_controls", "true_path",
]

WAYPOINTS_M = np.array([
    (12.649533, -41.588785), (44.736760, -54.984424), (85.546729, -45.015576),
    (93.646417, -17.289720), (64.985981, 5.763240), (71.839564, 31.619938),
    (71.216511, 70.560748), (33.521807, 76.479751), (12.961059, 51.557632),
    (-32.521807, 67.445483), (-74.889408, 69.003115), (-97.319315, 41.900312),
    (-107.599688, 6.386293), (-86.415888, -25.700935), (-83.923676, -64.018692),
    (-39.375389, -81.464174), (-17.568536, -51.557632),
])
LANDMARKS_M = np.array([
    (2.992212, -25.700935), (32.898754, -33.177570), (24.799065, -68.380062),
    (75.266355, -65.576324), (73.708723, -35.669782), (98.630841, 3.894081),
    (49.409657, 26.947040), (80.250779, 59.968847), (54.705607, 88.629283),
    (13.272586, 80.841121), (-16.322430, 49.065421), (-65.855140, 83.644860),
    (-96.384735, 60.591900), (-76.135514, 36.292835), (-87.350467, -21.339564),
    (-103.549844, -32.242991), (-92.957944, -77.725857), (-55.886293, -55.919003),
    (-35.325545, -19.158879), (-56.197819, 16.355140), (-7.288162, 19.781931),
    (25.733645, 3.271028), (-19.560988, 80.144417), (-41.750583, 46.232530),
    (25.402139, 26.854309), (91.386987, 28.238467), (-13.721621, -79.033829),
    (-52.845381, -92.183337), (-86.129773, 15.088960), (-127.005343, 22.701833),
    (-25.984292, 4.707770), (56.350784, -17.438769), (51.679291, -83.186305),
    (21.314582, -96.335813), (48.175670, 57.997879),
])


@dataclass(frozen=True)
class WorldConfig:
    """Truth: vehicle, controller, sensor and noise (Table 1 defaults). Angles in radians."""

    speed_mps: float = 3.0
    max_steer_rad: float = math.radians(30.0)
    max_steer_rate_radps: float = math.radians(20.0)
    wheelbase_m: float = 4.0
    dt_control_s: float = 0.025
    sigma_speed_mps: float = 0.5
    sigma_steer_rad: float = math.radians(5.0)
    max_range_m: float = 30.0
    dt_observe_s: float = 0.2
    sigma_range_m: float = 0.1
    sigma_bearing_rad: float = math.radians(1.0)
    at_waypoint_m: float = 1.0
    n_loops: int = 2
    n_steps: int | None = 8225     # None: run until the laps are done (about 17,560 steps)
    landmark_stride: int = 1       # keep every k-th landmark of the map (sparser maps)
    waypoints_m: tuple[tuple[float, ...], ...] = field(default_factory=lambda: tuple(map(tuple, WAYPOINTS_M)))
    landmarks_m: tuple[tuple[float, ...], ...] = field(default_factory=lambda: tuple(map(tuple, LANDMARKS_M)))

    @property
    def observe_every_steps(self) -> int:
        """Observation period in whole control steps (integer counting, see SLAM.md pitfall)."""
        ratio = self.dt_observe_s / self.dt_control_s
        k = round(ratio)
        if k < 1 or abs(ratio - k) > 1e-6:
            raise ValueError(
                f"dt_observe_s ({self.dt_observe_s}) must be a whole multiple of dt_control_s "
                f"({self.dt_control_s})"
            )
        return k

    @property
    def Q(self) -> np.ndarray:
        """True odometry noise covariance over [speed, steer]."""
        return np.diag([self.sigma_speed_mps ** 2, self.sigma_steer_rad ** 2])

    @property
    def R(self) -> np.ndarray:
        """True range-bearing noise covariance."""
        return np.diag([self.sigma_range_m ** 2, self.sigma_bearing_rad ** 2])

    def landmarks(self) -> np.ndarray:
        """(L, 2) landmarks of this world after thinning by `landmark_stride`."""
        if self.landmark_stride < 1:
            raise ValueError("landmark_stride must be >= 1")
        return np.asarray(self.landmarks_m, dtype=float)[:: self.landmark_stride]

    def validate(self) -> None:
        _ = self.observe_every_steps    # raises unless dt_observe_s is a whole multiple of dt_control_s
        if self.n_steps is not None and self.n_steps < 1:
            raise ValueError("n_steps must be >= 1")
        for name in ("speed_mps", "wheelbase_m", "dt_control_s", "max_range_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("sigma_speed_mps", "sigma_steer_rad", "sigma_range_m", "sigma_bearing_rad"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if len(self.waypoints_m) < 1:
            raise ValueError("need at least one waypoint")


@dataclass
class WorldRun:
    """One seeded truth run. Step k (0-based) moves pose k -> k+1 with odometry[k]."""

    true_pose: np.ndarray              # (N+1, 3) [x_m, y_m, phi_rad]; row 0 is the start (0, 0, 0)
    odometry: np.ndarray               # (N, 2) noisy [speed_mps, steer_rad] the filters receive
    obs_step: np.ndarray               # (K,) step index k after which observation j is taken
    obs_ids: list[np.ndarray]          # K arrays (n_j,) of true landmark indices
    obs_z: list[np.ndarray]            # K arrays (n_j, 2) noisy [range_m, bearing_rad]
    landmarks_m: np.ndarray            # (L, 2) true landmarks

    @property
    def n_steps(self) -> int:
        return len(self.odometry)


def true_controls(cfg: WorldConfig) -> np.ndarray:
    """Noise-free [speed, steer] per step along the waypoint laps: (N, 2). Deterministic."""
    waypoints = np.asarray(cfg.waypoints_m, dtype=float)
    pose = np.zeros(3)
    steer, i_wp, loops_left = 0.0, 0, cfg.n_loops
    max_steps = cfg.n_steps if cfg.n_steps is not None else 10 ** 7
    controls: list[tuple[float, float]] = []
    while len(controls) < max_steps:
        steer, i_wp = steer_toward_waypoint(
            pose, waypoints, i_wp, steer, cfg.at_waypoint_m,
            cfg.max_steer_rate_radps, cfg.max_steer_rad, cfg.dt_control_s,
        )
        if i_wp == -1:
            loops_left -= 1
            if loops_left <= 0:
                break
            i_wp = 0
        pose = _move_scalar(pose, cfg.speed_mps, steer, cfg)
        controls.append((cfg.speed_mps, steer))
    return np.asarray(controls, dtype=float).reshape(-1, 2)


def _move_scalar(pose: np.ndarray, speed: float, steer: float, cfg: WorldConfig) -> np.ndarray:
    # math-module version of vehicle.move: the truth loop is scalar and runs ~10^4 times
    d = speed * cfg.dt_control_s
    phi = pose[2] + d * math.sin(steer) / cfg.wheelbase_m
    phi = (phi + math.pi) % (2 * math.pi) - math.pi
    return np.array([pose[0] + d * math.cos(steer + pose[2]), pose[1] + d * math.sin(steer + pose[2]), phi])


def true_path(cfg: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free controls (N, 2) and the true poses they drive through (N+1, 3) from (0, 0, 0)."""
    controls = true_controls(cfg)
    n = len(controls)
    true_pose = np.zeros((n + 1, 3))
    for k in range(n):
        true_pose[k + 1] = _move_scalar(true_pose[k], controls[k, 0], controls[k, 1], cfg)
    return controls, true_pose


def drive(cfg: WorldConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vehicle's run, shared by every sensor: (true_pose (N+1, 3), odometry (N, 2) with its
    noise drawn from rng, obs_step: the steps after which the sensor observes)."""
    cfg.validate()
    controls, true_pose = true_path(cfg)
    n = len(controls)
    odometry = controls + rng.standard_normal((n, 2)) * [cfg.sigma_speed_mps, cfg.sigma_steer_rad]
    every = cfg.observe_every_steps
    return true_pose, odometry, np.arange(every - 1, n, every)   # after steps 7, 15, 23, ... (every 8th)


def simulate_world(cfg: WorldConfig, rng: np.random.Generator) -> WorldRun:
    """Truth poses, noisy odometry and noisy range-bearing observations from one stream."""
    true_pose, odometry, obs_step = drive(cfg, rng)
    landmarks = cfg.landmarks()
    obs_ids, obs_z = [], []
    sigma_z = np.array([cfg.sigma_range_m, cfg.sigma_bearing_rad])
    for k in obs_step:
        pose = true_pose[k + 1]
        ids = np.flatnonzero(visible_mask(pose, landmarks, cfg.max_range_m))
        z = observe(pose, landmarks[ids]) + rng.standard_normal((len(ids), 2)) * sigma_z
        obs_ids.append(ids)
        obs_z.append(z)
    return WorldRun(true_pose, odometry, obs_step, obs_ids, obs_z, landmarks)


def dead_reckoning(run: WorldRun, cfg: WorldConfig) -> np.ndarray:
    """Odometry-only path (N+1, 3): the drift a filter must beat."""
    pose = np.zeros((run.n_steps + 1, 3))
    for k in range(run.n_steps):
        pose[k + 1] = _move_scalar(pose[k], run.odometry[k, 0], run.odometry[k, 1], cfg)
    return pose
