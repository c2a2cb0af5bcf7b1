"""An independent oracle, run by Debian's system Python (python3-mrcal): solve camsensor's corners
with mrcal and report mrcal's own projection uncertainty.

Reads JSON on stdin, writes JSON on stdout (tests/core/test_projection_uncertainty.py drives it):

    in:  {"lensmodel": "LENSMODEL_OPENCV4", "imagersize": [w, h], "spacing_m": s, "board_wh": [cols, rows],
          "frames": [{"ids": [...], "uv": [[u, v], ...]}], "intrinsics": [...], "T_cam_board": [4x4, ...],
          "pixels": [[u, v], ...], "ranges_m": [...], "observed_pixel_uncertainty": sigma}
    out: {"intrinsics": [...], "rms_px": ..., "worstdirection_stdev": {"<range>": [...], "inf": [...]}}

The solve starts from camsensor's solution (the same optimum, reached by mrcal's own solver),
without regularization or outlier rejection, so both solve the same least-squares problem; the
corner noise sigma is passed in, so both scale the same covariance.
"""

import json
import sys

import mrcal
import numpy as np


def main():
    job = json.load(sys.stdin)
    cols, rows = job["board_wh"]
    frames = job["frames"]
    obs = np.zeros((len(frames), rows, cols, 3))
    obs[..., 2] = -1.0                             # weight < 0: not observed (a partial ChArUco view)
    for f, frame in enumerate(frames):
        ids = np.asarray(frame["ids"], dtype=int)
        uv = np.asarray(frame["uv"], dtype=float)
        obs[f, ids // cols, ids % cols, :2] = uv
        obs[f, ids // cols, ids % cols, 2] = 1.0
    T = np.asarray(job["T_cam_board"], dtype=float)
    Rt = np.concatenate([T[:, :3, :3], T[:, None, :3, 3]], axis=1)          # (N, 4, 3)
    inputs = dict(
        intrinsics=np.array([job["intrinsics"]], dtype=float),
        extrinsics_rt_fromref=np.zeros((0, 6)),
        frames_rt_toref=mrcal.rt_from_Rt(Rt),
        points=None,
        observations_board=obs,
        indices_frame_camintrinsics_camextrinsics=np.array([[f, 0, -1] for f in range(len(frames))], dtype=np.int32),
        observations_point=None, indices_point_camintrinsics_camextrinsics=None,
        lensmodel=job["lensmodel"],
        imagersizes=np.array([job["imagersize"]], dtype=np.int32),
        calibration_object_spacing=float(job["spacing_m"]),
        calobject_warp=None,
        do_optimize_intrinsics_core=True, do_optimize_intrinsics_distortions=True,
        do_optimize_extrinsics=True, do_optimize_frames=True, do_optimize_calobject_warp=False,
        do_apply_outlier_rejection=False, do_apply_regularization=False, verbose=False)
    stats = mrcal.optimize(**inputs)
    model = mrcal.cameramodel(optimization_inputs=inputs, icam_intrinsics=0)
    lensmodel, intrinsics = model.intrinsics()
    q = np.asarray(job["pixels"], dtype=float)
    v = mrcal.unproject(q, lensmodel, intrinsics, normalize=True)
    sigma = float(job["observed_pixel_uncertainty"])
    out = {"intrinsics": intrinsics.tolist(), "rms_px": float(stats["rms_reproj_error__pixels"]),
           "worstdirection_stdev": {}}
    for r in job["ranges_m"]:
        out["worstdirection_stdev"][str(r)] = mrcal.projection_uncertainty(
            v * r, model, what="worstdirection-stdev", observed_pixel_uncertainty=sigma).tolist()
    out["worstdirection_stdev"]["inf"] = mrcal.projection_uncertainty(
        v, model, atinfinity=True, what="worstdirection-stdev", observed_pixel_uncertainty=sigma).tolist()
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
