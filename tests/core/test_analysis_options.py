"""AnalysisOptions.fix / board_warp: validation, JSON round trip, and their effect on the pipeline."""

import numpy as np
import pytest

from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View, calibrate
from camsensor.core.detection import Detection
from camsensor.core.synthetic import default_camera, exact_views, random_poses

BOARD = BoardSpec.chessboard(9, 6, 40.0)


def test_fix_and_board_warp_round_trip_and_validation():
    opts = AnalysisOptions(model="opencv5", fix=["k3", "tangential"], board_warp=True)
    assert opts.fix == ("k3", "tangential")
    data = opts.to_dict()
    assert data["fix"] == ["k3", "tangential"] and data["board_warp"] is True
    # identity: from_dict(to_dict(x)) == x
    assert AnalysisOptions.from_dict(data) == opts
    assert AnalysisOptions().fix == () and AnalysisOptions().board_warp is False
    with pytest.raises(ValueError, match="cannot fix 'k3' with model 'radtan'"):
        AnalysisOptions(model="radtan", fix=("k3",))
    with pytest.raises(ValueError, match="board_warp must be true or false"):
        AnalysisOptions(board_warp="yes")


def _views(bend_mm, sigma_px, n, seed):
    cam = default_camera("opencv5")
    rng = np.random.default_rng(seed)
    poses = random_poses(BOARD, cam, (0.5, 1.2), n, rng, max_tilt_deg=35)
    return [View(f"v{i:02d}", obj, px + rng.normal(0, sigma_px, px.shape), ids)
            for i, (obj, px, ids) in enumerate(exact_views(cam, BOARD, poses, bend_mm=bend_mm))]


def test_leverages_count_fixed_and_warp_parameters():
    views = _views((1.0, 1.0), 0.2, 8, seed=3)
    for fix, warp, n_free in [(("k3",), False, 8), (("tangential", "principal_point"), True, 5 + 2),
                              (("aspect_ratio", "k1"), True, 7 + 2)]:
        res = calibrate(views, (640, 480), "opencv5", fix=fix, board_warp=warp)
        # identity: trace of the hat matrix = rank of J = free intrinsics (+ 2 warp) + 6 per view
        assert res.leverage.sum() == pytest.approx(n_free + 6 * len(views), rel=1e-9)


def test_pipeline_with_board_warp_reports_residuals_of_the_bent_board():
    sigma_px = 0.1
    views = _views((3.0, 1.5), sigma_px, 24, seed=5)
    images = [ImageInput(v.name, "s", Detection(name=v.name, found=True, reason=None, image_size_px=(640, 480),
                                                corners_px=v.image_points_px, ids=v.ids, detector="given",
                                                square_px=None)) for v in views]
    sessions = [SessionInput("s", (0.5, 1.2))]
    flat = run_analysis(BOARD, sessions, images, AnalysisOptions(model="opencv5"))
    bent = run_analysis(BOARD, sessions, images, AnalysisOptions(model="opencv5", board_warp=True))

    def group_sigma(result):   # the per-axis sigma of the session's group, from the analysis residuals
        return np.array(next(g for g in result["groups"] if g["label"] == "s")["sigma_px"])
    # oracle: the noise drawn, 0.1 px per axis; the analysis residuals are those of the bent
    # board: within 10% of it (sampling sd ~1.5%), the flat fit's far above
    np.testing.assert_allclose(group_sigma(bent), sigma_px, rtol=0.10)
    assert np.all(group_sigma(flat) > 2 * sigma_px)
    assert bent["options"]["board_warp"] is True
    # the bow is model error: the flat fit calls most of its residual variance systematic and
    # warns; with the warp estimated the fraction is that of pure noise (|f| < 0.03, as in
    # tests/core/test_systematic.py) and the warp is the truth's within 3 std
    cal_flat, cal_bent = flat["sensor_model"]["calibration"], bent["sensor_model"]["calibration"]
    assert cal_flat["systematic_fraction"] > 0.5
    assert abs(cal_bent["systematic_fraction"]) < 0.03
    # the model-error parts put the bow on the target (its shape), and only the flat fit warns of it
    assert flat["model_error"]["shares"]["board_field"] > 0.5
    assert any("the target's" in w for w in flat["warnings"])
    assert abs(bent["model_error"]["shares"]["board_field"]) < 0.03
    assert not any("the target's" in w for w in bent["warnings"])
    # the cross-validation runs with the warp (each fold estimates its own) and, with the bent
    # board's residuals, its held-out coverage is that of a right R (within its band)
    v = bent["validation"]
    assert "skipped" not in v and not v["folds_failed"] and v["n"] == sum(len(x.ids) for x in views)
    assert v["coverage95_band"][0] <= v["coverage95"] <= v["coverage95_band"][1], v
    assert not any("cross-validation" in w for w in bent["warnings"])
    warp = cal_bent["board_warp_mm"]
    assert abs(warp["x"] - 3.0) < 3 * warp["x_std"] and abs(warp["y"] - 1.5) < 3 * warp["y_std"]
