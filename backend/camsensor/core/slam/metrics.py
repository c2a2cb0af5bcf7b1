"""Scoring one filter run against the truth: path and landmark errors, NEES, divergence.

The scored estimate is selectable: "mean" (the weighted particle mean, the simulator's
plotted path; EKF: the state) or "best" (the highest-weight particle). NEES is always
taken about the scored estimate with the posterior's second moment about it, so a
consistent filter gives E[NEES] = 3 (pose x, y, phi).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camsensor.core.slam.angles import wrap_angle
from camsensor.core.slam.estimate import SlamEstimate

__all__ = ["landmark_errors", "nees_series", "pose_errors", "run_metrics"]

CHI2_3_95 = 7.814727903251178   # chi-square(3) 95% quantile (scipy.stats.chi2.ppf(0.95, 3))


def pose_errors(true_pose: np.ndarray, est_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (N,) in metres and heading error (N,) in radians, wrapped."""
    d = est_pose - true_pose
    return np.hypot(d[:, 0], d[:, 1]), wrap_angle(d[:, 2])


def nees_series(true_pose: np.ndarray, est_pose: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Pose NEES e^T P^-1 e per step (N,), e = est - truth with the heading wrapped."""
    d = est_pose - true_pose
    d[:, 2] = wrap_angle(d[:, 2])
    lam, V = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    proj = np.einsum("nji,nj->ni", V, d)
    nees: np.ndarray = np.sum(proj * proj / np.clip(lam, 1e-300, None), axis=-1)
    return nees


def landmark_errors(true_landmarks_m: np.ndarray, est: SlamEstimate, which: str,
                    seen_ids: np.ndarray) -> dict[str, Any]:
    """RMS distance of the final map to the truth over the landmarks the vehicle saw.

    Known association compares slot = id; unknown association matches each seen true
    landmark to the nearest estimated one and also counts extra (spurious) landmarks.
    """
    lm = est.landmarks(which)
    valid = est.landmark_valid
    if len(seen_ids) == 0:
        return {"landmark_error_rms_m": float("nan"), "landmarks_mapped": 0, "landmarks_spurious": 0}
    if est.landmark_ids is not None:
        ok = valid[seen_ids]
        d = np.linalg.norm(lm[seen_ids[ok]] - true_landmarks_m[seen_ids[ok]], axis=1)
        return {"landmark_error_rms_m": float(np.sqrt(np.mean(d ** 2))) if len(d) else float("nan"),
                "landmarks_mapped": int(ok.sum()), "landmarks_spurious": 0}
    est_lm = lm[valid]
    if len(est_lm) == 0:
        return {"landmark_error_rms_m": float("nan"), "landmarks_mapped": 0, "landmarks_spurious": 0}
    dist = np.linalg.norm(true_landmarks_m[seen_ids][:, None, :] - est_lm[None, :, :], axis=2)
    d = dist.min(axis=1)
    return {"landmark_error_rms_m": float(np.sqrt(np.mean(d ** 2))), "landmarks_mapped": int(len(est_lm)),
            "landmarks_spurious": int(max(0, len(est_lm) - len(seen_ids)))}


def run_metrics(true_pose: np.ndarray, est: SlamEstimate, which: str, true_landmarks_m: np.ndarray,
                seen_ids: np.ndarray, first_obs_step: int, diverge_error_m: float,
                dead_reckoning_pose: np.ndarray | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scalar metrics, per-step series) of one run. NEES counts steps after the first observation."""
    pos_err, head_err = pose_errors(true_pose, est.pose(which))
    nees = nees_series(true_pose, est.pose(which), est.cov(which))
    nees_used = nees[first_obs_step + 1:]
    tail = pos_err[-max(1, len(pos_err) // 10):]
    m = {
        "path_error_accum_m": float(pos_err.sum()),
        "path_error_rms_m": float(np.sqrt(np.mean(pos_err ** 2))),
        "path_error_final_m": float(pos_err[-1]),
        "heading_error_rms_deg": float(np.degrees(np.sqrt(np.mean(head_err ** 2)))),
        "nees": float(np.mean(nees_used)),
        "nees_median": float(np.median(nees_used)),
        "nees_log10": float(np.log10(np.mean(nees_used))),
        "nees_in_95_fraction": float(np.mean(nees_used < CHI2_3_95)),
        "diverged": float(np.mean(tail) > diverge_error_m),
        "n_resamples": float(est.n_resamples),
    }
    for other in ("mean", "best"):
        e, _ = pose_errors(true_pose, est.pose(other))
        m[f"path_error_accum_{other}_m"] = float(e.sum())
    if dead_reckoning_pose is not None:
        m["dead_reckoning_error_accum_m"] = float(pose_errors(true_pose, dead_reckoning_pose)[0].sum())
    m.update(landmark_errors(true_landmarks_m, est, which, seen_ids))
    return m, {"position_error_m": pos_err, "nees": nees}
