"""The noise of a camera pair: the left/right correlation of a corner's pixel noise, the disparity
noise and the depth noise sigma_Z(range) = Z^2 sigma_d / (f B), each per range group with its interval.

Correlation. Both cameras see the same board corner at the same instant; whatever moves that
corner for both (the print, the board's flatness, shared blur) correlates their noise, which a
stereo or multi-camera filter must know. The joint fit itself also correlates the residuals (both
views share the frame's board pose), so the plain correlation of the residuals is biased (about
-h/(1-h), -0.03 with 54 corners a view). The estimate here is the method of moments that removes
it exactly: with r = (I - H) e, e's covariance D + rho C (D the per-corner variances, C the
pattern of the pairs scaled by sigma_a sigma_b) and H the fit's hat matrix,
    E[sum_k r_a,k r_b,k] = sum_k [(I-H) D (I-H)]_ab + rho sum_k [(I-H) C (I-H)]_ab,
so rho = (S - A) / B with S the sum of the products and A, B the two sums (per axis; the hat
matrix from rig_calibration.HatMatrix, per frame). Its 95% interval resamples frames (a frame is
the unit of replication: its corners share the board pose and the image's blur), within sessions.

Disparity and depth. In the rectified pair (rig_rectify.py) the disparity d = u_a - u_b of a
corner has the noise sigma_d^2 = sigma_a^2 + sigma_b^2 - 2 rho sigma_a sigma_b (rectified u,
leverage-corrected per camera) and the depth Z = f B / d the noise sigma_Z = Z^2 sigma_d / (f B).
The measured check: every pair of corners is triangulated with the calibrated rig and its depth
compared with the fitted board corner's: that scatter, per group, is what sigma_Z predicts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .image_bootstrap import resample_counts
from .rig import transform_points

if TYPE_CHECKING:
    from .rig_calibration import HatMatrix, RigCalibration

__all__ = [
    "DEPTH_FORMULA", "PairGroup", "camera_sigma_rows", "depth_curve", "moment_terms", "pair_noise",
    "triangulate",
]

CI_METHOD = "frame bootstrap (frames resampled within sessions), percentile 95%"
DEPTH_FORMULA = "sigma_Z(Z) = Z^2 sigma_d / (f B)"
DISPARITY_FORMULA = "sigma_d^2 = sigma_a^2 + sigma_b^2 - 2 rho sigma_a sigma_b (rectified u, px)"


@dataclass
class PairGroup:
    label: str
    source: str                          # "tag" | "measured" | "all"
    range_m: tuple[float, float] | None
    index: np.ndarray                    # indices into the pair list


def moment_terms(hat: HatMatrix, rows_a: np.ndarray, rows_b: np.ndarray, sigma_row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pair k and axis: A_k = [(I-H) D (I-H)]_(a_k, b_k) and B_k = [(I-H) C (I-H)]_(a_k, b_k),
    (K, 2) each. sigma_row: (N, 2) the noise sigma of every residual row (D = diag(sigma^2)).

    With H = Z Z^T inside a frame (Z = [Q | U] rows, the poses' and the global columns' bases) and
    U U^T across frames, only pair entries are formed: for a != b,
        A_k = -(d_a + d_b) H_ab + Z_a G_f Z_b + U_a (W - W_f) U_b,   G_f = Z_f^T D Z_f,
    W = U^T D U over all rows and W_f its share of frame f; and, each row being in one pair at most,
        B_k = s_k (1 - H_aa - H_bb) + sum_j s_j (H_a,p_j H_q_j,b + H_a,q_j H_p_j,b),   s = sigma_a sigma_b,
    the sum over the frame's pairs with Z, over the other frames' with U alone."""
    K = len(rows_a)
    A, B = np.zeros((K, 2)), np.zeros((K, 2))
    n_rows = len(sigma_row)
    f_all, pos_all = hat.components(np.arange(n_rows))
    Q_all = hat.Q[f_all, pos_all].reshape(n_rows, 2, -1)                # (N, 2, 6), u then v
    U_all = hat.U[f_all * hat.two_l + pos_all].reshape(n_rows, 2, -1)   # (N, 2, k)
    var = sigma_row ** 2
    W = np.einsum("nai,na,naj->ij", U_all, var, U_all)
    frame_a = hat.frame_of_row[rows_a]
    # the global columns' share of H C H through other frames' pairs: U_a (V - V_f) U_b, per axis
    s_all = sigma_row[rows_a] * sigma_row[rows_b]                         # (K, 2)
    Ua, Ub = U_all[rows_a], U_all[rows_b]                                 # (K, 2, k)
    pair_outer = (np.einsum("kai,ka,kaj->akij", Ua, s_all, Ub)
                  + np.einsum("kai,ka,kaj->akij", Ub, s_all, Ua))         # (2, K, k, k)
    V = pair_outer.sum(axis=1)
    for f in np.unique(frame_a):
        rows_f = np.flatnonzero(hat.frame_of_row == f)
        ks = np.flatnonzero(frame_a == f)
        pa, pb = rows_a[ks], rows_b[ks]
        Z_f = np.concatenate([Q_all[rows_f], U_all[rows_f]], axis=2)      # (m, 2, 6 + k)
        W_f = np.einsum("nai,na,naj->ij", U_all[rows_f], var[rows_f], U_all[rows_f])
        for axis in (0, 1):
            G_f = np.einsum("nai,na,naj->ij", Z_f, var[rows_f], Z_f)
            Za = np.concatenate([Q_all[pa, axis], U_all[pa, axis]], axis=1)   # (k_f, 6 + k)
            Zb = np.concatenate([Q_all[pb, axis], U_all[pb, axis]], axis=1)
            Hab = np.einsum("ki,ki->k", Za, Zb)
            Haa = np.einsum("ki,ki->k", Za, Za)
            Hbb = np.einsum("ki,ki->k", Zb, Zb)
            da, db = var[pa, axis], var[pb, axis]
            outside = np.einsum("ki,ij,kj->k", U_all[pa, axis], W - W_f, U_all[pb, axis])
            A[ks, axis] = -(da + db) * Hab + np.einsum("ki,ij,kj->k", Za, G_f, Zb) + outside
            sk = sigma_row[pa, axis] * sigma_row[pb, axis]
            H_a_p = Za @ Za.T            # H between row a_k and a_j (the pairs' first rows)
            H_a_q = Za @ Zb.T            # a_k and b_j
            H_p_b = Za @ Zb.T            # a_j and b_k: (j, k) -> H_a_q transposed in its use below
            H_q_b = Zb @ Zb.T            # b_j and b_k
            cross = (np.einsum("kj,j,jk->k", H_a_p, sk, H_q_b) + np.einsum("kj,j,jk->k", H_a_q, sk, H_p_b))
            far = np.einsum("ki,ij,kj->k", U_all[pa, axis], V[axis] - pair_outer[axis, ks].sum(axis=0),
                            U_all[pb, axis])
            B[ks, axis] = sk * (1.0 - Haa - Hbb) + cross + far
    return A, B


def _frame_sums(values: np.ndarray, frame_of_pair: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(F, ...) sums of values (K, ...) per frame (frames: the frame ids, in order)."""
    pos = np.searchsorted(frames, frame_of_pair)
    out = np.zeros((len(frames),) + values.shape[1:])
    np.add.at(out, pos, values)
    return out


def pair_noise(rc: RigCalibration, a: int, b: int, groups: list[PairGroup], session_of_frame: dict[int, str],
               rect: dict[str, Any] | None, n_resamples: int = 999, rng: np.random.Generator | None = None) -> dict[str, Any]:
    """Correlation, disparity noise and depth noise of cameras a and b, per group of pairs.

    rc: a RigCalibration; groups index the pairs rc.corner_pairs[(a, b)]; session_of_frame: the
    stratum of each frame id for the bootstrap; rect: rig_rectify.rectify_pair(a, b) (or None: no
    disparity or depth, e.g. fisheye)."""
    from .rig_rectify import rectified_px

    rng = rng if rng is not None else np.random.default_rng(0)
    rows_a, rows_b = rc.corner_pairs[(a, b)]
    r_a, r_b = rc.residuals_px[rows_a], rc.residuals_px[rows_b]          # observed - projected
    h_a, h_b = rc.leverage[rows_a], rc.leverage[rows_b]
    frame_of_obs = np.array([o.frame for o in rc.observations])
    frame_of_pair = frame_of_obs[rc.observation_of_row[rows_a]]
    frames = np.unique(frame_of_pair)
    strata = [session_of_frame.get(int(f), "") for f in frames]
    weights = resample_counts(np.array(strata), n_resamples, rng)        # (B, F)

    # per-row noise sigma for the moment terms: the group's leverage-corrected sigma for paired
    # rows, the camera's over all its corners for the others
    sigma_row = camera_sigma_rows(rc)
    sig_groups = {}
    for g in groups:
        i = g.index
        sa = np.sqrt(np.sum(r_a[i] ** 2, axis=0) / np.sum(1 - h_a[i], axis=0))
        sb = np.sqrt(np.sum(r_b[i] ** 2, axis=0) / np.sum(1 - h_b[i], axis=0))
        sig_groups[g.label] = (sa, sb)
        sigma_row[rows_a[i]] = sa
        sigma_row[rows_b[i]] = sb
    assert rc.hat is not None, "calibrate_rig always keeps the hat matrix"
    A, B = moment_terms(rc.hat, rows_a, rows_b, sigma_row)
    prod = r_a * r_b

    geometry = None
    if rect is not None:
        geometry = _stereo_geometry(rc, a, b, rows_a, rows_b, rect, rectified_px)

    out = []
    for g in groups:
        i = g.index
        def fs(v: np.ndarray, frame_of_row: np.ndarray = frame_of_pair[i]) -> np.ndarray:
            return _frame_sums(v, frame_of_row, frames)
        S_f, A_f, B_f = fs(prod[i]), fs(A[i]), fs(B[i])                   # (F, 2)
        rho = (S_f.sum(0) - A_f.sum(0)) / B_f.sum(0)
        rho_pooled = float((S_f.sum() - A_f.sum()) / B_f.sum())
        with np.errstate(invalid="ignore", divide="ignore"):
            boot = ((weights @ S_f) - (weights @ A_f)) / (weights @ B_f)     # (B, 2)
            boot_pooled = ((weights @ S_f).sum(1) - (weights @ A_f).sum(1)) / (weights @ B_f).sum(1)
        ci = [_correlation_ci(boot[:, k]) for k in (0, 1)]
        sa, sb = sig_groups[g.label]
        plain = [float(np.corrcoef(r_a[i, k], r_b[i, k])[0, 1]) if len(i) > 2 else None for k in (0, 1)]
        entry = {
            "label": g.label, "source": g.source, "range_m": list(g.range_m) if g.range_m else None,
            "n_pairs": int(len(i)), "n_frames": int(len(np.unique(frame_of_pair[i]))),
            "correlation_uv": [_clip(rho[0]), _clip(rho[1])], "correlation_ci95_uv": ci,
            "correlation": _clip(rho_pooled), "correlation_ci95": _correlation_ci(boot_pooled),
            "plain_correlation_uv": plain,
            "sigma_px": {rc.camera_names[a]: sa.tolist(), rc.camera_names[b]: sb.tolist()},
        }
        if geometry is not None and rect is not None:   # (a geometry only with a rect)
            entry.update(_depth_entry(geometry, i, frame_of_pair, frames, weights, rho[0 if rect["horizontal"] else 1],
                                      boot[:, 0 if rect["horizontal"] else 1]))
        out.append(entry)
    doc = {"pair": [rc.camera_names[a], rc.camera_names[b]], "groups": out, "ci95_method": CI_METHOD,
           "correlation_method": "method of moments on the joint fit's residuals, the fit's own correlation "
                                 "(its hat matrix) removed; plain_correlation_uv is the residuals' Pearson r"}
    if geometry is not None:
        doc.update({"disparity_formula": DISPARITY_FORMULA, "depth_formula": DEPTH_FORMULA,
                    "f_px": geometry["f_px"], "baseline_m": geometry["baseline_m"]})
    return doc


def _clip(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _percentile_ci(values: np.ndarray) -> list[float] | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 10:
        return None
    return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))]


def _correlation_ci(values: np.ndarray) -> list[float] | None:
    ci = _percentile_ci(values)
    return None if ci is None else [max(-1.0, ci[0]), min(1.0, ci[1])]


def camera_sigma_rows(rc: RigCalibration) -> np.ndarray:
    """(N, 2): each row's camera's leverage-corrected sigma per axis over all its corners."""
    out = np.empty_like(rc.residuals_px)
    for c in range(len(rc.cameras)):
        rows = rc.camera_rows(c)
        s = np.sqrt(np.sum(rc.residuals_px[rows] ** 2, axis=0) / np.sum(1 - rc.leverage[rows], axis=0))
        out[rows] = s
    sigma_rows: np.ndarray = out
    return sigma_rows


def triangulate(cam_a: Camera, cam_b: Camera, T_b_a: np.ndarray, uv_a: np.ndarray, uv_b: np.ndarray,
                X0_a: np.ndarray, iterations: int = 8) -> np.ndarray:
    """(N, 3) points in camera a's frame that best reproject onto uv_a and uv_b (least squares in
    pixels, Gauss-Newton from X0_a with the cameras' analytic Jacobians)."""
    X = np.array(X0_a, dtype=float)
    R, t = T_b_a[:3, :3], T_b_a[:3, 3]
    for _ in range(iterations):
        pa, _, Ja = cam_a.project_with_jacobians(X)
        pb, _, Jb = cam_b.project_with_jacobians(X @ R.T + t)
        Jb = Jb @ R
        J = np.concatenate([Ja, Jb], axis=1)                              # (N, 4, 3)
        r = np.concatenate([uv_a - pa, uv_b - pb], axis=1)                # (N, 4)
        JtJ = np.einsum("nki,nkj->nij", J, J)
        step = np.linalg.solve(JtJ, np.einsum("nki,nk->ni", J, r)[..., None])[..., 0]
        X = X + step
        if np.max(np.abs(step)) < 1e-12:
            break
    return X


def _stereo_geometry(rc: RigCalibration, a: int, b: int, rows_a: np.ndarray, rows_b: np.ndarray, rect: dict[str, Any],
                     rectified_px: Callable[[Camera, np.ndarray, npt.ArrayLike, npt.ArrayLike], np.ndarray]
                     ) -> dict[str, Any]:
    """Rectified residuals, depths and triangulation errors of every pair of corners."""
    cam_a, cam_b = rc.cameras[a], rc.cameras[b]
    obs_a = np.concatenate([o.view.image_points_px for o in rc.observations])[rows_a]
    obs_b = np.concatenate([o.view.image_points_px for o in rc.observations])[rows_b]
    proj_a, proj_b = obs_a - rc.residuals_px[rows_a], obs_b - rc.residuals_px[rows_b]
    ra = rectified_px(cam_a, obs_a, rect["R1"], rect["P1"]) - rectified_px(cam_a, proj_a, rect["R1"], rect["P1"])
    rb = rectified_px(cam_b, obs_b, rect["R2"], rect["P2"]) - rectified_px(cam_b, proj_b, rect["R2"], rect["P2"])
    # the fitted board corners in camera a's frame: what the joint fit says each corner is
    T_a0 = rc.T_cam_cam0[a]
    board_m = np.concatenate([o.view.object_points_m for o in rc.observations])[rows_a]
    obs_k = rc.observation_of_row[rows_a]
    fitted = np.empty((len(rows_a), 3))
    for k in np.unique(obs_k):
        sel = obs_k == k
        fitted[sel] = transform_points(T_a0 @ rc.frame_pose(rc.observations[k].frame), board_m[sel])
    T_b_a = rc.T(b, a)
    tri = triangulate(cam_a, cam_b, T_b_a, obs_a, obs_b, fitted)
    along = 0 if rect["horizontal"] else 1
    return {"rect_res_a": ra[:, along], "rect_res_b": rb[:, along], "h_a": rc.leverage[rows_a, along],
            "h_b": rc.leverage[rows_b, along], "depth_m": fitted[:, 2], "tri_error_m": tri[:, 2] - fitted[:, 2],
            "f_px": float(rect["f_px"]), "baseline_m": float(rect["baseline_m"])}


def _depth_entry(geo: dict[str, Any], i: np.ndarray, frame_of_pair: np.ndarray, frames: np.ndarray, weights: np.ndarray,
                 rho: float, rho_boot: np.ndarray) -> dict[str, Any]:
    """Disparity sigma (rectified px), sigma_Z predicted at the group's corners and the measured
    triangulation scatter, each with its frame-bootstrap interval."""
    fs: Callable[[np.ndarray], np.ndarray] = lambda v: _frame_sums(v, frame_of_pair[i], frames)   # noqa: E731
    ss = fs(np.stack([geo["rect_res_a"][i] ** 2, 1 - geo["h_a"][i], geo["rect_res_b"][i] ** 2, 1 - geo["h_b"][i],
                      geo["tri_error_m"][i] ** 2, 1 - 0.5 * (geo["h_a"][i] + geo["h_b"][i]),
                      geo["depth_m"][i] ** 4, np.ones(len(i))], axis=1))   # (F, 8)
    fB = geo["f_px"] * geo["baseline_m"]

    def stats(tot: np.ndarray, rho_: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sa2, sb2 = tot[..., 0] / tot[..., 1], tot[..., 2] / tot[..., 3]
        sd = np.sqrt(np.maximum(sa2 + sb2 - 2 * rho_ * np.sqrt(sa2 * sb2), 0.0))
        z4 = tot[..., 6] / tot[..., 7]                                       # mean Z^4 over the corners
        predicted = np.sqrt(z4) * sd / fB                                    # RMS over the corners of Z^2 sd/(fB)
        measured = np.sqrt(tot[..., 4] / tot[..., 5])
        return sd, predicted, measured

    sd, pred, meas = stats(ss.sum(0), rho)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd_b, pred_b, meas_b = stats(weights @ ss, rho_boot)
    z = geo["depth_m"][i]
    return {"mean_depth_m": float(np.mean(z)), "disparity_sigma_px": float(sd),
            "disparity_sigma_ci95_px": _percentile_ci(sd_b),
            "depth_sigma_m": float(pred), "depth_sigma_ci95_m": _percentile_ci(pred_b),
            "triangulation_sigma_m": float(meas), "triangulation_sigma_ci95_m": _percentile_ci(meas_b)}


def depth_curve(f_px: float, baseline_m: float, disparity_sigma_px: float, depth_m: np.ndarray) -> np.ndarray:
    """sigma_Z at depths Z: Z^2 sigma_d / (f B), metres."""
    z = np.asarray(depth_m, dtype=float)
    sigma_z_m: np.ndarray = z * z * disparity_sigma_px / (f_px * baseline_m)
    return sigma_z_m
