"""EKF-SLAM with 3D landmarks and the stereo pixel measurement (known association).

The measurement noise is R = sigma(range)^2 I_3 per landmark, with sigma given by a
function of the *predicted* range (the filter never sees the true range): the
range-aware model passes the sensor model's sigma_px, a constant model a constant.
Besides the estimate the run reports each measurement's NIS (3 dof) with its predicted
range, so consistency can be read per range band.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from camsensor.core.slam.estimate import SlamEstimate
from camsensor.core.slam.angles import wrap_angle
from camsensor.core.slam.stereo_camera import landmark_from_stereo, observe_with_jacobians
from camsensor.core.slam.vehicle import motion_jacobians, move
from camsensor.core.slam.world import WorldConfig, WorldRun

if TYPE_CHECKING:
    from camsensor.core.slam.sensor_adapter import CameraNoiseModel

__all__ = ["run_visual_ekf"]


def run_visual_ekf(run: WorldRun, world: WorldConfig, cam: CameraNoiseModel, baseline_m: float,
                   sigma_px_of_range: Callable[[np.ndarray], np.ndarray] | None, Q: np.ndarray,
                   sigma_px_of_obs: Callable[[int, np.ndarray, np.ndarray], np.ndarray] | None = None
                   ) -> tuple[SlamEstimate, np.ndarray, np.ndarray]:
    """Returns (SlamEstimate, nis (K_meas,), predicted range (K_meas,)).

    sigma_px_of_obs(observation index, rows of that observation, predicted ranges), when given,
    replaces sigma_px_of_range: a front end's R that also depends on the observation (ORB's level)."""
    if sigma_px_of_obs is None:
        assert sigma_px_of_range is not None, "run_visual_ekf needs sigma_px_of_range or sigma_px_of_obs"
        sigma_px_of_obs = lambda j, rows, r: sigma_px_of_range(r)   # noqa: E731
    L, N = len(run.landmarks_m), run.n_steps
    n_max = 3 + 3 * L
    x = np.zeros(n_max)
    P = np.zeros((n_max, n_max))
    n = 3
    slot_of_id: dict[int, int] = {}
    pose = np.zeros((N + 1, 3))
    cov = np.zeros((N + 1, 3, 3))
    nis_all: list[float] = []
    range_all: list[float] = []
    n_updates = 0
    obs_at = {int(k): j for j, k in enumerate(run.obs_step)}
    for k in range(N):
        speed, steer = run.odometry[k]
        G_pose, G_u = motion_jacobians(x[:3], speed, steer, world.wheelbase_m, world.dt_control_s)
        x[:3] = move(x[:3], speed, steer, world.wheelbase_m, world.dt_control_s)
        P[:3, :3] = G_pose @ P[:3, :3] @ G_pose.T + G_u @ Q @ G_u.T
        P[:3, 3:n] = G_pose @ P[:3, 3:n]
        P[3:n, :3] = P[:3, 3:n].T
        j = obs_at.get(k)
        if j is not None and len(run.obs_ids[j]):
            z, ids = run.obs_z[j], run.obs_ids[j]
            old = np.array([int(i) in slot_of_id for i in ids], dtype=bool)
            if old.any():
                slots = np.array([slot_of_id[int(i)] for i in ids[old]])
                cols = 3 + 3 * slots[:, None] + np.arange(3)               # (k, 3) state columns
                z_hat, H_pose, H_lm, r_hat = observe_with_jacobians(x[:3], x[cols], cam, baseline_m)
                kk = len(slots)
                idx = np.concatenate([np.arange(3), cols.ravel()])
                H = np.zeros((3 * kk, len(idx)))
                for r in range(kk):
                    H[3 * r:3 * r + 3, :3] = H_pose[r]
                    H[3 * r:3 * r + 3, 3 + 3 * r:6 + 3 * r] = H_lm[r]
                sig = sigma_px_of_obs(j, np.flatnonzero(old), r_hat)
                Rm = np.diag(np.repeat(sig ** 2, 3))
                v = (z[old] - z_hat).ravel()
                PHt = P[:n, idx] @ H.T                                      # (n, 3k)
                S = H @ PHt[idx] + Rm
                K = np.linalg.solve(S, PHt.T).T
                for r in range(kk):
                    b = slice(3 * r, 3 * r + 3)
                    nis_all.append(float(v[b] @ np.linalg.solve(S[b, b], v[b])))
                range_all.extend(r_hat.tolist())
                x[:n] += K @ v
                x[2] = wrap_angle(x[2])
                Pn = P[:n, :n]                      # a view: update in place (n^2 traffic dominates)
                Pn -= K @ PHt.T                     # K S K^T = K (P H^T)^T
                n_updates += 1
                if n_updates % 50 == 0:
                    Pn[...] = 0.5 * (Pn + Pn.T)
            for row in np.flatnonzero(~old):
                lm, G_p, G_z = landmark_from_stereo(x[:3], z[row], cam, baseline_m)
                p_range = np.linalg.norm(lm - np.array([x[0], x[1], 0.0]))
                s2 = float(sigma_px_of_obs(j, np.array([row]), np.array([p_range]))[0]) ** 2
                x[n:n + 3] = lm
                P[n:n + 3, n:n + 3] = G_p @ P[:3, :3] @ G_p.T + s2 * (G_z @ G_z.T)
                P[n:n + 3, :n] = G_p @ P[:3, :n]
                P[:n, n:n + 3] = P[n:n + 3, :n].T
                slot_of_id[int(ids[row])] = (n - 3) // 3
                n += 3
        pose[k + 1] = x[:3]
        cov[k + 1] = P[:3, :3]
    lm = np.full((L, 3), np.nan)
    valid = np.zeros(L, dtype=bool)
    for lid, slot in slot_of_id.items():
        lm[lid] = x[3 + 3 * slot:6 + 3 * slot]
        valid[lid] = True
    est = SlamEstimate(pose, pose, cov, cov, lm, lm.copy(), valid, np.arange(L))
    return est, np.array(nis_all), np.array(range_all)
