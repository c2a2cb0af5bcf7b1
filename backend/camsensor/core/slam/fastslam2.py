"""FastSLAM 2.0, the variant of Bailey & Nieto's simulator, vectorised over particles.

Each particle carries a Gaussian pose (mean, covariance) that the shared noisy odometry
propagates; at an observation the pose proposal is refined with each associated
landmark in turn (relinearised EKF update with the innovation covariance
S = Hf Pf Hf^T + R), a pose is drawn from it, and the weight is multiplied by
likelihood(z | drawn pose, map marginalised) * prior / proposal. Landmark EKFs are then
updated from the drawn pose, the particles resampled (stratified) when Neff < 0.75 M,
and new landmarks added from the drawn pose. Weights stay in log form.

Arrays: M particles, C landmark slots per particle. Known association uses slot = true
landmark index; unknown association fills slots in order of creation per particle.
"""

from __future__ import annotations

import numpy as np

from camsensor.core.slam.angles import wrap_angle
from camsensor.core.slam.estimate import SlamEstimate
from camsensor.core.slam.filter_config import FilterConfig
from camsensor.core.slam.gaussian import LOG_2PI, log_density, log_density_2d, solve_2x2, sqrt_psd, symmetrize
from camsensor.core.slam.range_bearing import landmark_from_observation, observe_with_jacobians
from camsensor.core.slam.resampling import normalize_log_weights, stratified_resample
from camsensor.core.slam.vehicle import motion_jacobians, move
from camsensor.core.slam.world import WorldConfig, WorldRun

__all__ = ["run_fastslam2"]

NEW = -1        # association code: the measurement starts a new landmark
DISCARD = -2    # between the gates: neither associated nor new (unknown association only)


def _tr(A: np.ndarray) -> np.ndarray:
    return np.swapaxes(A, -1, -2)


class _Particles:
    """The particle set as arrays, so every operation is one numpy call over all particles."""

    def __init__(self, M: int, C: int, jitter: float) -> None:
        self.pose = np.zeros((M, 3))
        self.pose_cov = np.tile(np.eye(3) * jitter, (M, 1, 1))
        self.log_w = np.full(M, -np.log(M))
        self.lm = np.zeros((M, C, 2))
        self.lm_cov = np.zeros((M, C, 2, 2))
        self.lm_valid = np.zeros((M, C), dtype=bool)
        self.n_lm = np.zeros(M, dtype=int)

    def take(self, idx: np.ndarray) -> None:
        for name in ("pose", "pose_cov", "lm", "lm_cov", "lm_valid", "n_lm"):
            setattr(self, name, getattr(self, name)[idx])
        self.log_w = np.full(len(idx), -np.log(len(idx)))


def run_fastslam2(run: WorldRun, world: WorldConfig, cfg: FilterConfig, rng: np.random.Generator) -> SlamEstimate:
    """Run FastSLAM 2.0 over a truth run; rng is the filter's own stream (proposal draws, resampling)."""
    cfg.validate()
    M, L, N = cfg.n_particles, len(run.landmarks_m), run.n_steps
    known = cfg.association == "known"
    C = L if known else (cfg.landmark_capacity or 3 * L + 10)
    P = _Particles(M, C, cfg.pose_jitter_m2)
    Q, R = cfg.Q(world.Q), cfg.R
    log_p0 = -0.5 * cfg.gate_associate_nis - LOG_2PI - 0.5 * np.log(np.linalg.det(R))
    out = _Recorder(N)
    out.record(0, P)
    obs_at = {int(k): j for j, k in enumerate(run.obs_step)}
    n_resamples, neff_min = 0, float(M)
    for k in range(N):
        speed, steer = run.odometry[k]
        G_pose, G_u = motion_jacobians(P.pose, speed, steer, world.wheelbase_m, world.dt_control_s)
        P.pose_cov = G_pose @ P.pose_cov @ _tr(G_pose) + G_u @ Q @ _tr(G_u)
        P.pose = move(P.pose, speed, steer, world.wheelbase_m, world.dt_control_s)
        j = obs_at.get(k)
        if j is not None and len(run.obs_ids[j]):
            resampled, neff = _observe(P, run.obs_z[j], run.obs_ids[j], cfg, R, log_p0, known, rng)
            n_resamples += resampled
            neff_min = min(neff_min, neff)
        out.record(k + 1, P)
    return out.finish(P, known, n_resamples, neff_min)


def _observe(P: _Particles, z: np.ndarray, ids: np.ndarray, cfg: FilterConfig, R: np.ndarray, log_p0: float,
             known: bool, rng: np.random.Generator) -> tuple[int, float]:
    M = len(P.pose)
    n = len(z)
    rows = np.arange(M)
    pose0, pose_cov0 = P.pose.copy(), P.pose_cov.copy()
    assoc = np.full((M, n), NEW)
    if known:
        seen = P.lm_valid[0, ids]               # shared by all particles under known association
        assoc[:, seen] = ids[seen]
    used = np.zeros(P.lm_valid.shape, dtype=bool)
    # 1. sequential proposal refinement, relinearised at the current proposal mean
    for i in range(n):
        if not known:
            assoc[:, i] = _associate(P, z[i], used, R, cfg)
            hit = assoc[:, i] >= 0
            used[rows[hit], assoc[hit, i]] = True
        slot = assoc[:, i]
        hit = slot >= 0
        if not hit.any():
            continue
        s = np.where(hit, slot, 0)
        z_hat, H_pose, H_lm = observe_with_jacobians(P.pose, P.lm[rows, s])
        S_lm = H_lm @ P.lm_cov[rows, s] @ _tr(H_lm) + R
        v = z[i] - z_hat
        v[:, 1] = wrap_angle(v[:, 1])
        # Kalman form of Pv <- (Hv^T S_lm^-1 Hv + Pv^-1)^-1, mean <- mean + Pv Hv^T S_lm^-1 v
        S = H_pose @ P.pose_cov @ _tr(H_pose) + S_lm
        K = P.pose_cov @ _tr(H_pose) @ solve_2x2(S)
        K[~hit] = 0.0
        P.pose = P.pose + np.einsum("mij,mj->mi", K, v)
        P.pose[:, 2] = wrap_angle(P.pose[:, 2])
        P.pose_cov = symmetrize(P.pose_cov - K @ S @ _tr(K))
    # 2. draw the pose from the proposal; weight *= prior / proposal
    drawn = P.pose + np.einsum("mij,mj->mi", sqrt_psd(P.pose_cov), rng.standard_normal((M, 3)))
    drawn[:, 2] = wrap_angle(drawn[:, 2])
    d_prior = drawn - pose0
    d_prior[:, 2] = wrap_angle(d_prior[:, 2])
    d_prop = drawn - P.pose
    d_prop[:, 2] = wrap_angle(d_prop[:, 2])
    P.log_w = P.log_w + log_density(d_prior, pose_cov0) - log_density(d_prop, P.pose_cov)
    P.pose = drawn
    P.pose_cov = np.tile(np.eye(3) * cfg.pose_jitter_m2, (M, 1, 1))
    # 3. likelihood at the drawn pose (map marginalised) and landmark EKF updates, all pairs at once
    m_idx, i_idx = np.nonzero(assoc >= 0)
    any_hit = len(m_idx) > 0
    if any_hit:
        s_idx = assoc[m_idx, i_idx]
        mu, Pf = P.lm[m_idx, s_idx], P.lm_cov[m_idx, s_idx]
        z_hat, _, H_lm = observe_with_jacobians(P.pose[m_idx], mu)
        S = H_lm @ Pf @ _tr(H_lm) + R
        v = z[i_idx] - z_hat
        v[:, 1] = wrap_angle(v[:, 1])
        np.add.at(P.log_w, m_idx, log_density_2d(v, S))
        K = Pf @ _tr(H_lm) @ solve_2x2(S)
        P.lm[m_idx, s_idx] = mu + np.einsum("kij,kj->ki", K, v)
        P.lm_cov[m_idx, s_idx] = symmetrize(Pf - K @ S @ _tr(K))
    if not known:
        # a measurement that starts a landmark or is discarded scores like one at the association gate
        P.log_w = P.log_w + log_p0 * np.sum(assoc < 0, axis=1)
    # 4. resample on low effective sample size
    P.log_w = normalize_log_weights(P.log_w)
    # Neff inline, not resampling.effective_sample_size: that would normalise the weights again
    # (a few bits off), and w is needed for the resampling below anyway
    w = np.exp(P.log_w)
    neff = float(1.0 / np.sum(w * w))
    resampled = 0
    if (any_hit or not known) and neff < cfg.resample_fraction * M:
        keep = stratified_resample(w, rng)
        P.take(keep)
        assoc = assoc[keep]
        resampled = 1
    # 5. new landmarks from the drawn pose (no weight change)
    m_new, i_new = np.nonzero(assoc == NEW)
    if len(m_new):
        if known:
            s_new = ids[i_new]
        else:
            order = np.cumsum(assoc == NEW, axis=1) - 1          # 0, 1, ... per particle
            s_new = P.n_lm[m_new] + order[m_new, i_new]
            fits = s_new < P.lm_valid.shape[1]                   # full particles drop new landmarks
            m_new, i_new, s_new = m_new[fits], i_new[fits], s_new[fits]
        lm, _, G_z = landmark_from_observation(P.pose[m_new], z[i_new])
        P.lm[m_new, s_new] = lm
        P.lm_cov[m_new, s_new] = G_z @ R @ _tr(G_z)
        P.lm_valid[m_new, s_new] = True
        P.n_lm = P.lm_valid.sum(axis=1)
    return resampled, neff


def _associate(P: _Particles, z_i: np.ndarray, used: np.ndarray, R: np.ndarray, cfg: FilterConfig) -> np.ndarray:
    """Per particle nearest landmark by NIS (pose uncertainty included); NEW or DISCARD codes."""
    M = len(P.pose)
    C = max(1, int(P.n_lm.max()))            # slots fill from 0: look only at the used ones
    z_hat, H_pose, H_lm = observe_with_jacobians(P.pose[:, None, :], P.lm[:, :C])
    S = H_lm @ P.lm_cov[:, :C] @ _tr(H_lm) + H_pose @ P.pose_cov[:, None] @ _tr(H_pose) + R
    v = z_i - z_hat
    v[..., 1] = wrap_angle(v[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        nis = np.einsum("mci,mcij,mcj->mc", v, solve_2x2(S), v)
    nis = np.where(P.lm_valid[:, :C] & ~used[:, :C], nis, np.inf)
    best = np.argmin(nis, axis=1)
    best_nis = nis[np.arange(M), best]
    codes: np.ndarray = np.where(best_nis < cfg.gate_associate_nis, best,
                                 np.where(best_nis > cfg.gate_new_nis, NEW, DISCARD))
    return codes


class _Recorder:
    """Per-step estimates: weighted mean (circular heading) and best particle, with cloud moments."""

    def __init__(self, N: int) -> None:
        self.pose_mean = np.zeros((N + 1, 3))
        self.pose_best = np.zeros((N + 1, 3))
        self.cov_mean = np.zeros((N + 1, 3, 3))
        self.cov_best = np.zeros((N + 1, 3, 3))

    def record(self, k: int, P: _Particles) -> None:
        w = np.exp(normalize_log_weights(P.log_w))
        mean = w @ P.pose
        mean[2] = np.arctan2(w @ np.sin(P.pose[:, 2]), w @ np.cos(P.pose[:, 2]))
        best = P.pose[np.argmax(w)]
        inner = np.einsum("m,mij->ij", w, P.pose_cov)
        for center, pose_out, cov_out in ((mean, self.pose_mean, self.cov_mean), (best, self.pose_best, self.cov_best)):
            d = P.pose - center
            d[:, 2] = wrap_angle(d[:, 2])
            pose_out[k] = center
            cov_out[k] = inner + (d * w[:, None]).T @ d

    def finish(self, P: _Particles, known: bool, n_resamples: int, neff_min: float) -> SlamEstimate:
        w = np.exp(normalize_log_weights(P.log_w))
        b = int(np.argmax(w))
        if known:
            valid = P.lm_valid[0]
            lm_mean = np.einsum("m,mcj->cj", w, P.lm)
            ids = np.arange(P.lm.shape[1])
        else:
            # maps of different particles do not correspond slot by slot: score the best particle's map
            valid = P.lm_valid[b]
            lm_mean = P.lm[b].copy()
            ids = None
        return SlamEstimate(
            self.pose_mean, self.pose_best, self.cov_mean, self.cov_best,
            landmarks_mean_m=lm_mean, landmarks_best_m=P.lm[b].copy(), landmark_valid=valid.copy(),
            landmark_ids=ids, n_resamples=n_resamples, neff_min=neff_min,
        )
