"""The filter's side of an experiment: its noise models, particles, association, scoring."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FilterConfig"]

ASSOCIATIONS = ("known", "unknown")
ESTIMATES = ("mean", "best")


@dataclass(frozen=True)
class FilterConfig:
    """Defaults: Table 1 (100 particles, accurate R), Bailey's gates (NIS 4 / 25)."""

    n_particles: int = 100
    sigma_range_m: float = 0.1                  # the filter's R (the setting under test)
    sigma_bearing_rad: float = math.radians(1.0)
    sigma_speed_mps: float | None = None        # the filter's Q; None = the true value
    sigma_steer_rad: float | None = None
    association: str = "known"                  # "known" (landmark ids) or "unknown" (gated, per particle)
    gate_associate_nis: float = 4.0             # associate when NIS < this
    gate_new_nis: float = 25.0                  # create a landmark when NIS > this for all landmarks
    resample_fraction: float = 0.75             # resample when Neff < fraction * M
    estimate: str = "mean"                      # scored estimate: "mean" (weighted) or "best" particle
    landmark_capacity: int | None = None        # slots per particle for unknown association (None: 3 L + 10)
    pose_jitter_m2: float = 1e-10               # floor of each particle's pose covariance (keeps it invertible)

    @property
    def R(self) -> np.ndarray:
        return np.diag([self.sigma_range_m ** 2, self.sigma_bearing_rad ** 2])

    def Q(self, true_Q: np.ndarray) -> np.ndarray:
        sv = math.sqrt(true_Q[0, 0]) if self.sigma_speed_mps is None else self.sigma_speed_mps
        sg = math.sqrt(true_Q[1, 1]) if self.sigma_steer_rad is None else self.sigma_steer_rad
        return np.diag([sv ** 2, sg ** 2])

    def validate(self) -> None:
        if self.n_particles < 1:
            raise ValueError("n_particles must be >= 1")
        if self.sigma_range_m <= 0 or self.sigma_bearing_rad <= 0:
            raise ValueError("the filter's R must be positive (sigma_range_m, sigma_bearing_rad > 0)")
        if self.association not in ASSOCIATIONS:
            raise ValueError(f"association must be one of {ASSOCIATIONS}, not {self.association!r}")
        if self.estimate not in ESTIMATES:
            raise ValueError(f"estimate must be one of {ESTIMATES}, not {self.estimate!r}")
        if not 0.0 < self.resample_fraction <= 1.0:
            raise ValueError("resample_fraction must be in (0, 1]")
        if self.gate_new_nis < self.gate_associate_nis:
            raise ValueError("gate_new_nis must be >= gate_associate_nis")
