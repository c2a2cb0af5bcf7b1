"""One observation step of FastSLAM 2.0 and EKF-SLAM pinned against exact Gaussian algebra.

The NEES tests elsewhere have bands wide enough that a filter with a wrong importance
weight or a likelihood that ignores the map covariance still passes them. Here one step
is compared with an independent computation written out below: the range-bearing model
h and its Jacobians by central differences (not range_bearing.py), and the linear-Gaussian
posterior and evidence in information form (not the filters' Kalman form).

For a linearised measurement z = h(x, m) + v, v ~ N(0, R), pose prior N(x0, Sx) and
landmark N(m0, Pm):
  the FastSLAM 2.0 proposal is the Gaussian posterior of the pose given z, with the map
  marginalised: Sx' = (Sx^-1 + Hx^T Sm^-1 Hx)^-1, x' = x0 + Sx' Hx^T Sm^-1 (z - h(x0, m0)),
  Sm = Hm Pm Hm^T + R;
  its weight p(z | x) p(x) / q(x) is then the evidence, the same for every draw x:
  N(z; h(x0, m0), Hx Sx Hx^T + Hm Pm Hm^T + R) (all observed landmarks stacked).
With small pose and map spreads at ~10 m the linearisation error is ~0.01 nat (measured,
see the weight test), far under the 0.3 to 3 nat a wrong weight makes.
"""

import numpy as np
import pytest

from camsensor.core.slam import fastslam2 as fs
from camsensor.core.slam.ekf_slam import _Ekf
from camsensor.core.slam.filter_config import FilterConfig


def _h(pose, lm):
    """Range and bearing of lm from pose (independent of range_bearing.py)."""
    dx, dy = lm[0] - pose[0], lm[1] - pose[1]
    return np.array([np.hypot(dx, dy), np.angle(np.exp(1j * (np.arctan2(dy, dx) - pose[2])))])


def _jac(f, x, eps=1e-6):
    """Central-difference Jacobian of f at x (bearing differences wrapped)."""
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = eps
        d = f(x + e) - f(x - e)
        d[1] = np.angle(np.exp(1j * d[1]))
        cols.append(d / (2 * eps))
    return np.array(cols).T


def _log_normal(v, S):
    return float(-0.5 * (v @ np.linalg.solve(S, v) + np.linalg.slogdet(2 * np.pi * S)[1]))


def _exact(x0, Sx, lms, Pms, zs, R):
    """Posterior of the pose (information form) and log evidence of the stacked observations."""
    Hx = np.vstack([_jac(lambda x, m=m: _h(x, m), x0) for m in lms])                 # (2k, 3)
    Hm = [_jac(lambda m: _h(x0, m), m) for m in lms]                            # k x (2, 2)
    Sm = np.zeros((2 * len(lms), 2 * len(lms)))
    for i, (H, Pm) in enumerate(zip(Hm, Pms)):
        Sm[2 * i:2 * i + 2, 2 * i:2 * i + 2] = H @ Pm @ H.T + R
    v = np.concatenate([z - _h(x0, m) for z, m in zip(zs, lms)])
    v[1::2] = np.angle(np.exp(1j * v[1::2]))
    info = np.linalg.inv(Sx) + Hx.T @ np.linalg.solve(Sm, Hx)
    S_post = np.linalg.inv(info)
    x_post = x0 + S_post @ Hx.T @ np.linalg.solve(Sm, v)
    return x_post, S_post, _log_normal(v, Hx @ Sx @ Hx.T + Sm)


def _particles(M, x0s, Sxs, lms, Pms):
    P = fs._Particles(M, len(lms[0]), 1e-10)
    P.pose, P.pose_cov = np.array(x0s, float), np.array(Sxs, float)
    P.lm, P.lm_cov = np.array(lms, float), np.array(Pms, float)
    P.lm_valid[:] = True
    P.n_lm[:] = len(lms[0])
    return P


R = np.diag([0.1 ** 2, np.radians(1.0) ** 2])           # Table 1's accurate R
CFG = FilterConfig(resample_fraction=1e-9)              # never resample: keep the step's weights
LM0 = np.array([[8.0, 3.0], [6.0, -7.0]])               # two known landmarks ahead, ~8.5 and ~9.2 m
Z = np.array([_h([0.3, -0.2, 0.05], LM0[0]) + [0.12, -0.01],      # observations off the prediction
              _h([0.3, -0.2, 0.05], LM0[1]) + [-0.08, 0.015]])
IDS = np.array([0, 1])


def _step(P, seed):
    return fs._observe(P, Z, IDS, CFG, R, 0.0, True, np.random.default_rng(seed))


def test_fastslam2_proposal_is_the_gaussian_pose_posterior():
    # Oracle: the exact posterior (information form, module docstring) vs 40000 draws of identical
    # particles. Tolerances: mean 4 standard errors sqrt(diag(S') / M); covariance 4% of each
    # diagonal entry (relative sd of a variance estimate sqrt(2 / M) = 0.7%, plus linearisation).
    M = 40000
    x0 = np.array([0.0, 0.0, 0.0])
    Sx = np.diag([0.2 ** 2, 0.2 ** 2, 0.03 ** 2])           # a vague prior, a well-known map:
    Pm = [np.diag([0.05 ** 2, 0.04 ** 2]), np.array([[0.003, 0.001], [0.001, 0.002]])]  # z informs the pose
    P = _particles(M, [x0] * M, [Sx] * M, [LM0] * M, [Pm] * M)
    _step(P, 1)
    x_post, S_post, _ = _exact(x0, Sx, LM0, Pm, Z, R)
    draws = P.pose
    se = np.sqrt(np.diag(S_post) / M)
    assert np.all(np.abs(draws.mean(axis=0) - x_post) < 4 * se), (draws.mean(axis=0), x_post, se)
    C = np.cov(draws.T)
    assert np.diag(C) == pytest.approx(np.diag(S_post), rel=0.04), (np.diag(C), np.diag(S_post))
    # the measurement moved the pose: the test is not satisfied by the prior
    assert np.all(np.abs(x_post - x0) > 10 * se)
    assert np.all(np.diag(S_post) < 0.5 * np.diag(Sx))


def test_fastslam2_weight_is_the_evidence_with_the_map_marginalised():
    # Oracle: log N(z; h(x0, m0), Hx Sx Hx^T + blockdiag(Hm Pm Hm^T + R)) per particle, exact algebra.
    # Six particles with different pose priors, pose covariances and map covariances, so the
    # normalised weights differ by several nats. Tolerance 0.03 nat on the log-weight differences: the
    # filter's weight equals the evidence only for a linear h, and the linearisation error measured
    # over 100 draws of this setup is at most 0.013 nat. Fails (checked) with the prior / proposal ratio
    # dropped from the weight and with S = R instead of Hm Pm Hm^T + R in the likelihood or the proposal
    # (each puts some particle 0.3 to 3 nat off).
    rng = np.random.default_rng(5)
    M = 6
    x0s = [np.array([0.3, -0.2, 0.05]) + rng.normal(0, [0.1, 0.1, 0.01]) for _ in range(M)]
    Sxs = [np.diag(rng.uniform(0.5, 2.0, 3) * [0.03 ** 2, 0.03 ** 2, 0.005 ** 2]) for _ in range(M)]
    lms = [LM0 + rng.normal(0, 0.1, (2, 2)) for _ in range(M)]
    Pms = [[np.diag(rng.uniform(0.002, 0.03, 2)) for _ in range(2)] for _ in range(M)]
    expected = np.array([_exact(x0s[m], Sxs[m], lms[m], Pms[m], Z, R)[2] for m in range(M)])
    for seed in (1, 2, 3):                       # the evidence does not depend on the draw
        P = _particles(M, x0s, Sxs, lms, Pms)
        _step(P, seed)
        got = P.log_w - P.log_w[0]
        assert got == pytest.approx(expected - expected[0], abs=0.03), (got, expected - expected[0])
    assert np.ptp(expected) > 2.0                # the weights really differ: the check has teeth


def test_ekf_update_is_the_exact_gaussian_posterior():
    # Oracle: exact joint Gaussian conditioning of the state [pose, l1, l2] on both observations,
    # in information form, with central-difference Jacobians. Both are linearised at the same prior
    # mean, so they agree up to the central differences' error (eps = 1e-6, smooth h; measured 4e-11):
    # tolerance 1e-7 absolute on the mean and covariance. Fails (checked) with S = R (map and pose
    # covariance ignored) in the innovation covariance, and with a wrong sign of d(bearing)/d(phi).
    x0 = np.array([0.3, -0.2, 0.05])
    P0 = np.zeros((7, 7))
    A = np.random.default_rng(7).normal(0, 1, (7, 7)) * 0.05
    P0[:] = A @ A.T + np.diag([0.01, 0.01, 1e-4, 0.02, 0.03, 0.01, 0.04])     # correlated, full rank
    ekf = _Ekf(2)
    ekf.x[:3], ekf.x[3:] = x0, LM0.ravel()
    ekf.P[:] = P0
    ekf.n = 7
    ekf.slot_id = [0, 1]
    ekf.update(Z, [0, 1], R)

    xs = np.concatenate([x0, LM0.ravel()])
    H = np.zeros((4, 7))
    for i in range(2):
        H[2 * i:2 * i + 2] = _jac(lambda s, i=i: _h(s[:3], s[3 + 2 * i:5 + 2 * i]), xs)
    v = np.concatenate([Z[i] - _h(x0, LM0[i]) for i in range(2)])
    Rs = np.kron(np.eye(2), R)
    post = np.linalg.inv(np.linalg.inv(P0) + H.T @ np.linalg.solve(Rs, H))
    x_post = xs + post @ H.T @ np.linalg.solve(Rs, v)
    assert ekf.x[:7] == pytest.approx(x_post, abs=1e-7)
    assert ekf.P[:7, :7] == pytest.approx(post, abs=1e-7)
    assert np.max(np.abs(x_post - xs)) > 0.01    # the update moved the state
