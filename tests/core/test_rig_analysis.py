"""The rig pipeline end to end on the OpenCV left/right pairs: the result document, each camera's
analysis on the joint solve, the pairing's reasons and the checks that catch the hand-off traps."""

from __future__ import annotations

import doctest
from dataclasses import replace

import numpy as np
import pytest
import yaml
from rig_helpers import opencv_pair_inputs, rig_image_inputs
from rig_truth import synthetic_rig_observations

from camsensor.core import rig, rig_pairing
from camsensor.core.analysis import SessionInput
from camsensor.core.board import BoardSpec
from camsensor.core.options import AnalysisOptions
from camsensor.core.rig_analysis import RigImageInput, run_rig_analysis
from camsensor.core.rig_exports import rig_export_files
from camsensor.core.rig_options import RigOptions
from camsensor.core.sensor_model_schema import validate_sensor_model
from camsensor.core.synthetic_rig import SyntheticRig, stereo_rig

FAST = AnalysisOptions(model="radtan", validation_folds=0, bootstrap_resamples=199)


def _run(images=None, options=FAST, board=None, **rig_options):
    b, sessions, imgs = opencv_pair_inputs("camsensor")
    return run_rig_analysis(board or b, sessions, imgs if images is None else images, options,
                            RigOptions(**rig_options), plot_data=False)


@pytest.fixture(scope="module")
def result():
    b, sessions, imgs = opencv_pair_inputs("camsensor")
    return run_rig_analysis(b, sessions, imgs, AnalysisOptions(model="radtan"), RigOptions(expected_baseline_mm=83.6))


def test_the_rig_result_holds_every_camera_and_the_rig(result):
    assert result["schema"] == "camsensor.analysis/1"
    r = result["rig"]
    assert [c["name"] for c in r["cameras"]] == ["cam0", "cam1"]
    assert set(result["rig_cameras"]) == {"cam1"}
    assert r["pairing"] == {"rule": {"rig": "digits"}, "max_skew_ms": 5.0, "n_frames": 13, "unpaired": []}
    assert r["joint_calibration"]["n_corner_pairs"] == {"cam0-cam1": 702}
    validate_sensor_model(result["sensor_model"])
    validate_sensor_model(result["rig_cameras"]["cam1"]["sensor_model"])
    # each camera's analysis is on the joint solve: its camera is the rig's, its statistics are today's
    cam1 = result["rig_cameras"]["cam1"]
    assert cam1["sensor_model"]["camera"] == r["cameras"][1]["camera"]
    assert {g["source"] for g in cam1["groups"]} == {"tag", "measured"}
    assert cam1["sensor_model"]["validation"]["k"] == 5
    assert len(cam1["corners"]["du_px"]) == 702
    # the plots the rig view draws
    assert len(result["rig_plots"]["frames"]) == 13
    assert len(result["rig_plots"]["pairs"][0]["across_px"]) == 702


def test_the_baseline_and_its_std_and_the_datasheet_check(result):
    b = result["rig"]["baselines"][0]
    # oracle: cv2.stereoCalibrate on the same corners (tests/core/test_rig_calibration.py): 83.17 mm
    assert abs(1e3 * b["baseline_m"] - 83.17) < 0.02
    assert 0.02 < 1e3 * b["baseline_std_m"] < 0.06 and b["baseline_std_independent_m"] > 0
    exp = result["rig"]["checks"]["expected_baseline"]
    assert exp["expected_mm"] == 83.6 and exp["difference_sigmas"] > 3
    assert any("the datasheet says 83.6 mm" in w for w in result["warnings"])


def test_the_datasheet_baseline_in_metres_is_caught():
    out = _run(expected_baseline_mm=0.0832)
    assert any("expected baseline 0.0832 mm looks like metres" in w for w in out["rig"]["warnings"])
    assert out["rig"]["checks"]["expected_baseline"]["unit_hint"] == "metres"


def test_swapped_camera_folders_are_caught():
    # the right camera's images given as "left" and the left's as "right"
    _b, _s, imgs = opencv_pair_inputs("camsensor")
    swapped = [replace(i, camera={"cam0": "right", "cam1": "left"}[i.camera]) for i in imgs]
    out = _run(swapped, cameras=["left", "right"])
    side = out["rig"]["checks"]["direction"][0]
    assert side["side"] == "left"
    assert any("right is to the LEFT of left" in w and "folders look swapped" in w for w in out["rig"]["warnings"])
    ros = [r for r in out["rig"]["rectification"] if r["pair"] == ["left", "right"]][0]
    assert ros["Tx_px_m"] > 0   # what ROS stereo nodes would get


def test_a_square_size_in_metres_is_caught():
    # chessboard:9x6:0.025 (metres typed where mm are asked): every length 1000 times too small
    out = _run(board=BoardSpec.parse("chessboard:9x6:0.025"))
    assert any("is 0.0832 mm" in w and "--board takes it in mm (25, not 0.025)" in w for w in out["rig"]["warnings"])


def test_an_image_without_a_partner_is_listed_and_still_used():
    _b, _s, imgs = opencv_pair_inputs("camsensor")
    imgs = [i for i in imgs if i.name != "cam1/right05.jpg"]
    out = _run(imgs)
    assert out["rig"]["pairing"]["unpaired"] == [
        {"camera": "cam0", "name": "cam0/left05.jpg", "session": "rig",
         "reason": "no image of cam1 with the number 5: used for cam0 alone"}]
    assert out["sensor_model"]["calibration"]["n_images_used"] == 13          # cam0 keeps it
    assert out["rig"]["joint_calibration"]["n_corner_pairs"] == {"cam0-cam1": 12 * 54}


def test_bad_rig_input_says_what_to_fix():
    _b, _s, imgs = opencv_pair_inputs("camsensor")
    with pytest.raises(ValueError, match="camera\\(s\\) cam2 have no images"):
        _run(cameras=["cam0", "cam1", "cam2"])
    few = [i for i in imgs if i.camera == "cam0" or i.name in ("cam1/right01.jpg", "cam1/right02.jpg")]
    with pytest.raises(ValueError, match="camera cam1: only 2 usable image"):
        _run(few)
    stranger = imgs + [RigImageInput("cam9/x.jpg", "rig", "cam9", imgs[0].detection)]
    with pytest.raises(ValueError, match="unknown camera\\(s\\) cam9"):
        _run(stranger)
    with pytest.raises(ValueError, match="board warp is not estimated for rigs"):
        _run(options=replace(FAST, board_warp=True))
    with pytest.raises(ValueError, match="camera name 'cam 1'"):
        RigOptions(cameras=["cam0", "cam 1"])


def test_load_rig_reads_the_file_back(result):
    loaded = rig.load_rig(result["sensor_model"])
    T = loaded.T("cam1", "cam0")
    assert np.abs(T - np.asarray(result["rig"]["transforms"]["T_cam1_cam0"])).max() == 0
    assert loaded.cameras["cam1"].camera.to_dict() == {k: v for k, v in result["rig"]["cameras"][1]["camera"].items()
                                                       if k in ("model", "image_size_px", "fx", "fy", "cx", "cy", "distortion")}
    # R(range) of each camera as the file gives it
    sigma = loaded.cameras["cam1"].sigma_px(0.3)
    assert 0.05 < float(sigma) < 0.3


@pytest.mark.parametrize("func", [rig.load_rig, rig_pairing.pair_images], ids=["load_rig", "pair_images"])
def test_docstring_examples_run(func):
    tests = doctest.DocTestFinder(recurse=False).find(func, func.__name__, globs={})
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    assert tests and runner.summarize(verbose=False).failed == 0


def test_a_three_camera_rig_and_its_camchain():
    # oracle: known truth, a third camera 0.2 m right of camera 0 (exact corners + 0.1 px noise), each
    # baseline within 3 std (over seeds 0-11 the z-scores have std 1.05 and 0.86; seed 9 draws a -3.0);
    # the Kalibr chain read back (cam2 <- cam1 <- cam0) maps camera 0's points onto camera 2's pixels
    pair = stereo_rig("radtan", baseline_m=0.1)
    wide = stereo_rig("radtan", baseline_m=0.2, rotation_deg=(-0.5, 0.8, 0.2))
    rig3 = SyntheticRig((*pair.cameras, wide.cameras[1]), (*pair.T_cam_cam0, wide.T_cam_cam0[1]))
    truth, board, obs = synthetic_rig_observations(seed=1, n_frames=8, sigma_px=0.1, rig=rig3, range_m=(0.7, 1.1))
    out = run_rig_analysis(board, [SessionInput("rig", None)], rig_image_inputs(obs), FAST,
                           RigOptions(cameras=["cam0", "cam1", "cam2"]), plot_data=False)
    baselines = {b["pair"][1]: b for b in out["rig"]["baselines"]}
    for name, want in (("cam1", 0.1), ("cam2", 0.2)):
        assert abs(baselines[name]["baseline_m"] - want) < 3 * baselines[name]["baseline_std_m"], baselines[name]
    assert [p["pair"] for p in out["rig"]["pair_noise"]] == [["cam0", "cam1"], ["cam0", "cam2"]]
    chain = yaml.safe_load(rig_export_files(out["sensor_model"], "kalibr")[0][0][2])
    assert list(chain) == ["cam0", "cam1", "cam2"] and chain["cam2"]["cam_overlaps"] == [0, 1]
    T20 = np.array(chain["cam2"]["T_cn_cnm1"]) @ np.array(chain["cam1"]["T_cn_cnm1"])
    loaded = rig.load_rig(out["sensor_model"])
    p0 = np.array([[0.05, 0.02, 1.0], [-0.1, 0.05, 0.8]])
    assert np.abs(loaded.project("cam2", p0) - loaded.cameras["cam2"].project(p0 @ T20[:3, :3].T + T20[:3, 3])).max() < 1e-9


def test_each_cameras_trust_stage_is_its_own_calibrations():
    # oracle: the single-camera pipeline on the same camera's images. The trust stage of a rig camera
    # propagates the Jacobians of that camera's own problem at the joint optimum, so its projection
    # uncertainty is the camera's calibrated alone, within the joint optimum's shift (~10% here)
    from camsensor.core.analysis import ImageInput, run_analysis

    b, sessions, imgs = opencv_pair_inputs("camsensor")
    out = run_rig_analysis(b, sessions, imgs, FAST, RigOptions(), plot_data=False)
    mono = run_analysis(b, sessions, [ImageInput(i.name, i.session, i.detection) for i in imgs if i.camera == "cam1"],
                        FAST, plot_data=False)
    rig_pu = out["rig_cameras"]["cam1"]["sensor_model"]["projection_uncertainty"]
    mono_pu = mono["sensor_model"]["projection_uncertainty"]
    for key in ("median_px", "max_px"):
        assert abs(rig_pu[key] / mono_pu[key] - 1) < 0.2, (key, rig_pu[key], mono_pu[key])
