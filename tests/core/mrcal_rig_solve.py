"""Solve a camera rig with mrcal (run by Debian's /usr/bin/python3, where python3-mrcal lives).

stdin: JSON {"lensmodel", "imagersizes": [[w, h], ...], "spacing_m", "board_wh": [W, H],
"intrinsics": [[...], ...] (the seed), "extrinsics_rt_fromref": [[6], ...] (cameras 1..),
"frames_rt_toref": [[6], ...], "observations": [{"frame", "camera", "ids", "px"}]}.
stdout: JSON with mrcal's solution: intrinsics, extrinsics_rt_fromref, rms_px.
Regularization and outlier rejection are off, so mrcal minimises the same sum of squared
reprojection errors camsensor does.
"""
import json
import sys

import numpy as np
import mrcal

req = json.loads(sys.stdin.read())
W, H = req["board_wh"]
obs = req["observations"]
board = np.full((len(obs), H, W, 3), -1.0)
index = np.zeros((len(obs), 3), dtype=np.int32)
for k, o in enumerate(obs):
    for i, (u, v) in zip(o["ids"], o["px"]):
        board[k, i // W, i % W] = (u, v, 1.0)
    index[k] = (o["frame"], o["camera"], o["camera"] - 1)
intrinsics = np.array(req["intrinsics"], dtype=float)
extrinsics = np.array(req["extrinsics_rt_fromref"], dtype=float).reshape(-1, 6)
frames = np.array(req["frames_rt_toref"], dtype=float).reshape(-1, 6)
stats = mrcal.optimize(intrinsics, extrinsics, frames, None, board, index, None, None, req["lensmodel"],
                       imagersizes=np.array(req["imagersizes"], dtype=np.int32),
                       calibration_object_spacing=float(req["spacing_m"]),
                       do_optimize_intrinsics_core=True, do_optimize_intrinsics_distortions=True,
                       do_optimize_extrinsics=True, do_optimize_frames=True, do_optimize_calobject_warp=False,
                       do_apply_outlier_rejection=False, do_apply_regularization=False, verbose=False)
print(json.dumps({"intrinsics": intrinsics.tolist(), "extrinsics_rt_fromref": extrinsics.tolist(),
                  "rms_px": float(stats["rms_reproj_error__pixels"])}))
