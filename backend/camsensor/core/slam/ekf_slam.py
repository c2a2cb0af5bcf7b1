"""EKF-SLAM on the same world (the reference filter; after Bailey's ekfslam simulator).

State [x_m, y_m, phi_rad, l1x, l1y, l2x, ...]: landmarks are appended when first seen.
Association: known ids, or Bailey's gated nearest neighbour (associate when NIS < 4,
new landmark only when NIS > 25 for every landmark). Observations of one scan are
applied as one batch update.
"""

from __future__ import annotations

import numpy as np

from camsensor.core.slam.angles import wrap_angle
from camsensor.core.slam.estimate import SlamEstimate
from camsensor.core.slam.filter_config import FilterConfig
from camsensor.core.slam.range_bearing import landmark_from_observation, observe_with_jacobians
from camsensor.core.slam.vehicle import motion_jacobians, move
from camsensor.core.slam.world import WorldConfig, WorldRun

__all__ = ["run_ekf_slam"]


class _Ekf:
    def __init__(self, capacity: int) -> None:
        n = 3 + 2 * capacity
        self.x = np.zeros(n)
        self.P = np.zeros((n, n))
        self.n = 3                       # active state size
        self.slot_id: list[int] = []     # true landmark id per slot (-1 when unknown association)

    def predict(self, speed: float, steer: float, Q: np.ndarray, world: WorldConfig) -> None:
        n = self.n
        G_pose, G_u = motion_jacobians(self.x[:3], speed, steer, world.wheelbase_m, world.dt_control_s)
        self.x[:3] = move(self.x[:3], speed, steer, world.wheelbase_m, world.dt_control_s)
        P = self.P
        P[:3, :3] = G_pose @ P[:3, :3] @ G_pose.T + G_u @ Q @ G_u.T
        if n > 3:
            P[:3, 3:n] = G_pose @ P[:3, 3:n]
            P[3:n, :3] = P[:3, 3:n].T

    def predict_observation(self, slot: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        i = 3 + 2 * slot
        z_hat, H_pose, H_lm = observe_with_jacobians(self.x[:3], self.x[i:i + 2])
        return z_hat, H_pose, H_lm, i

    def update(self, z: np.ndarray, slots: list[int], R: np.ndarray) -> None:
        """Batch EKF update with measurements z (k, 2) of landmark slots (k,)."""
        n, k = self.n, len(slots)
        H = np.zeros((2 * k, n))
        v = np.zeros(2 * k)
        for r, (zi, slot) in enumerate(zip(z, slots)):
            z_hat, H_pose, H_lm, i = self.predict_observation(slot)
            H[2 * r:2 * r + 2, :3] = H_pose
            H[2 * r:2 * r + 2, i:i + 2] = H_lm
            v[2 * r] = zi[0] - z_hat[0]
            v[2 * r + 1] = wrap_angle(zi[1] - z_hat[1])
        P = self.P[:n, :n]
        PHt = P @ H.T
        S = H @ PHt + np.kron(np.eye(k), R)
        K = np.linalg.solve(S, PHt.T).T
        self.x[:n] += K @ v
        self.x[2] = wrap_angle(self.x[2])
        P -= K @ PHt.T                       # K S K^T = K (P H^T)^T; P is a view of self.P
        P[...] = 0.5 * (P + P.T)

    def augment(self, zi: np.ndarray, R: np.ndarray, landmark_id: int) -> None:
        n = self.n
        lm, G_pose, G_z = landmark_from_observation(self.x[:3], zi)
        self.x[n:n + 2] = lm
        P = self.P
        P[n:n + 2, n:n + 2] = G_pose @ P[:3, :3] @ G_pose.T + G_z @ R @ G_z.T
        P[n:n + 2, :n] = G_pose @ P[:3, :n]
        P[:n, n:n + 2] = P[n:n + 2, :n].T
        self.n = n + 2
        self.slot_id.append(landmark_id)

    def nis_all(self, zi: np.ndarray, R: np.ndarray) -> np.ndarray:
        """NIS of measurement zi against every landmark in the state: (n_landmarks,), all slots at once."""
        L = len(self.slot_id)
        z_hat, H_pose, H_lm = observe_with_jacobians(self.x[:3], self.x[3:3 + 2 * L].reshape(L, 2))
        H = np.concatenate([H_pose, H_lm], axis=-1)                          # (L, 2, 5) wrt [pose, landmark]
        idx = np.hstack([np.broadcast_to(np.arange(3), (L, 3)), 3 + 2 * np.arange(L)[:, None] + np.arange(2)])
        S = H @ self.P[idx[:, :, None], idx[:, None, :]] @ np.swapaxes(H, -1, -2) + R
        v = zi - z_hat
        v[:, 1] = wrap_angle(v[:, 1])
        nis: np.ndarray = (v[:, None, :] @ np.linalg.solve(S, v[:, :, None]))[:, 0, 0]
        return nis


def run_ekf_slam(run: WorldRun, world: WorldConfig, cfg: FilterConfig) -> SlamEstimate:
    """Run EKF-SLAM over a truth run (deterministic given the run: no filter randomness)."""
    cfg.validate()
    L, N = len(run.landmarks_m), run.n_steps
    known = cfg.association == "known"
    capacity = L if known else (cfg.landmark_capacity or 3 * L + 10)
    ekf = _Ekf(capacity)
    slot_of_id: dict[int, int] = {}
    Q, R = cfg.Q(world.Q), cfg.R
    pose = np.zeros((N + 1, 3))
    cov = np.zeros((N + 1, 3, 3))
    obs_at = {int(k): j for j, k in enumerate(run.obs_step)}
    for k in range(N):
        ekf.predict(run.odometry[k, 0], run.odometry[k, 1], Q, world)
        j = obs_at.get(k)
        if j is not None and len(run.obs_ids[j]):
            z, ids = run.obs_z[j], run.obs_ids[j]
            if known:
                old = np.array([int(i) in slot_of_id for i in ids], dtype=bool)
                slots = [slot_of_id[int(i)] for i in ids[old]]
                new = [(z[r], int(ids[r])) for r in np.flatnonzero(~old)]
                z_old = z[old]
            else:
                slots, z_old_list, new = [], [], []
                for zi in z:
                    nis = ekf.nis_all(zi, R) if ekf.slot_id else np.array([np.inf])
                    if ekf.slot_id and nis.min() < cfg.gate_associate_nis:
                        slots.append(int(np.argmin(nis)))
                        z_old_list.append(zi)
                    elif nis.min() > cfg.gate_new_nis:
                        new.append((zi, -1))
                z_old = np.array(z_old_list).reshape(-1, 2)
            if len(slots):
                ekf.update(z_old, slots, R)
            for zi, lid in new:
                if len(ekf.slot_id) < capacity:
                    if known:
                        slot_of_id[lid] = len(ekf.slot_id)
                    ekf.augment(zi, R, lid)
        pose[k + 1] = ekf.x[:3]
        cov[k + 1] = ekf.P[:3, :3]
    n_lm = len(ekf.slot_id)
    lm = np.full((capacity, 2), np.nan)
    lm[:n_lm] = ekf.x[3:3 + 2 * n_lm].reshape(-1, 2)
    valid = np.zeros(capacity, dtype=bool)
    valid[:n_lm] = True
    slot_ids: np.ndarray | None = None
    if known:
        # re-index the slots by true landmark id so the map compares slot by slot
        by_id = np.full((L, 2), np.nan)
        valid = np.zeros(L, dtype=bool)
        for lid, slot in slot_of_id.items():
            by_id[lid] = lm[slot]
            valid[lid] = True
        lm, slot_ids = by_id, np.arange(L)
    return SlamEstimate(pose, pose, cov, cov, lm, lm.copy(), valid, slot_ids)
