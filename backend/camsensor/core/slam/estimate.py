"""What a SLAM filter run returns, common to FastSLAM 2.0 and EKF-SLAM."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SlamEstimate"]


@dataclass
class SlamEstimate:
    """Per-step pose estimates (row k = after step k, row 0 = start) and the final map.

    'mean' is the posterior mean (FastSLAM: weighted particle mean, circular in heading;
    EKF: the state). 'best' is the highest-weight particle at that step (EKF: the state).
    cov_* is the second moment of the posterior about that estimate (FastSLAM: the
    particle cloud including each particle's own pose covariance), used for NEES.
    """

    pose_mean: np.ndarray          # (N+1, 3)
    pose_best: np.ndarray          # (N+1, 3)
    cov_mean: np.ndarray           # (N+1, 3, 3)
    cov_best: np.ndarray           # (N+1, 3, 3)
    landmarks_mean_m: np.ndarray   # (C, 2|3) final map (FastSLAM known association: weighted mean)
    landmarks_best_m: np.ndarray   # (C, 2|3) final map of the best particle
    landmark_valid: np.ndarray     # (C,) bool, slots holding a landmark in the scored map
    landmark_ids: np.ndarray | None  # (C,) true landmark index of each slot, None if unknown association
    n_resamples: int = 0
    neff_min: float = float("nan")

    def pose(self, which: str) -> np.ndarray:
        return self.pose_mean if which == "mean" else self.pose_best

    def cov(self, which: str) -> np.ndarray:
        return self.cov_mean if which == "mean" else self.cov_best

    def landmarks(self, which: str) -> np.ndarray:
        return self.landmarks_mean_m if which == "mean" else self.landmarks_best_m
