"""`camsensor analyze --rig` as a user runs it on the OpenCV left/right pairs: real processes,
real files, the rig's exports and the one-line messages for a wrong spec."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from camsensor.core.rig import load_rig
from camsensor.core.sensor_model_schema import validate_sensor_model

DATA = Path(__file__).parent / "data" / "opencv_left_right"
BOARD = ("--board", "chessboard:9x6:25")


def camsensor(*args):
    return subprocess.run([sys.executable, "-m", "camsensor.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def rig_args(left=f"{DATA}/left*.jpg", right=f"{DATA}/right*.jpg"):
    return ("--rig", f"cam0={left}", "--rig", f"cam1={right}")


def test_the_stereo_pairs_to_a_kalibr_camchain_and_the_json_model(tmp_path):
    chain, model = tmp_path / "camchain.yaml", tmp_path / "model.json"
    proc = camsensor("analyze", *BOARD, "--model", "radtan", *rig_args(), "--expected-baseline-mm", "83.6",
                     "--format", "kalibr", "--out", chain, "--result", tmp_path / "result.json", "--folds", "0")
    assert proc.returncode == 0, proc.stderr
    assert "[calibrate the rig]" in proc.stderr and "[cam1: statistics]" in proc.stderr
    out = proc.stdout
    # the joint solve equals cv2.stereoCalibrate on the same corners (tests/core/test_rig_calibration.py);
    # OpenCV's sample pairs reach 0.18 px with camsensor's corners
    rms_px = float(re.search(r"rig cam0, cam1: joint solve RMS (\d\.\d+) px", out).group(1))
    assert 0.15 < rms_px < 0.20 and "13 frames" in out
    assert "T_cam1_cam0: baseline 83.17" in out and "+- 0.0" in out
    assert "datasheet baseline 83.6 mm: measured 83.17" in out
    assert "pairing: rig: digits, 13 frames, every image paired" in out
    assert "rho_u" in out and "rectified cam0 - cam1 (alpha -1)" in out
    # the depth noise of the whole pair with its intervals: predicted | triangulated, each inside its own
    all_depth = next(line for line in out.splitlines() if line.strip().startswith("all") and "sigma_Z" in line)
    nums = [float(x) for x in re.findall(r"\d+\.\d+", all_depth.split("sigma_Z")[1])]
    assert len(nums) == 6 and nums[1] <= nums[0] <= nums[2] and nums[4] <= nums[3] <= nums[5], all_depth
    parsed = yaml.safe_load(chain.read_text())
    assert list(parsed) == ["cam0", "cam1"] and len(parsed["cam1"]["T_cn_cnm1"]) == 4
    proc = camsensor("analyze", *BOARD, "--model", "radtan", *rig_args(), "--out", model, "--folds", "0")
    assert proc.returncode == 0, proc.stderr
    import json

    doc = json.loads(model.read_text())
    validate_sensor_model(doc)
    assert load_rig(doc).names == ["cam0", "cam1"]


def test_a_format_of_one_file_per_camera_writes_both(tmp_path):
    proc = camsensor("analyze", *BOARD, "--model", "radtan", *rig_args(), "--format", "ros",
                     "--out", tmp_path / "stereo.yaml", "--folds", "0")
    assert proc.returncode == 0, proc.stderr
    left, right = tmp_path / "stereo-cam0-ros.yaml", tmp_path / "stereo-cam1-ros.yaml"
    assert f"wrote {left}, {right}" in proc.stdout
    P = yaml.safe_load(right.read_text())["projection_matrix"]["data"]
    assert P[3] < 0


def test_range_tagged_sessions_and_an_unpaired_image(tmp_path):
    # two sessions per camera (CAM:SESSION=PATH), and right05 missing: left05 is listed with its reason
    near, far = tmp_path / "near", tmp_path / "far"
    for d in (near, far):
        (d / "l").mkdir(parents=True)
        (d / "r").mkdir()
    for p in sorted(DATA.glob("*.jpg")):
        n = int(p.stem[-2:])
        if p.name == "right05.jpg":
            continue
        dest = (near if n <= 7 else far) / ("l" if p.name.startswith("left") else "r")
        shutil.copy(p, dest / p.name)
    proc = camsensor("analyze", *BOARD, "--model", "radtan",
                     "--rig", f"left:20-32cm={near}/l", "--rig", f"right:20-32cm={near}/r",
                     "--rig", f"left:28-50cm={far}/l", "--rig", f"right:28-50cm={far}/r",
                     "--out", tmp_path / "m.json", "--folds", "0")
    assert proc.returncode == 0, proc.stderr
    assert "unpaired 20-32cm/left/left05.jpg: no image of right with the number 5: used for left alone" in proc.stderr
    assert "T_right_left: baseline 83.2" in proc.stdout   # 83.204: left05 calibrates the left camera alone
    assert "20-32cm" in proc.stdout and "28-50cm" in proc.stdout


@pytest.mark.parametrize("extra,message", [
    (("--rig", "cam0"), "--rig 'cam0': write CAMERA=PATH or CAMERA:SESSION=PATH, e.g. --rig cam0=photos/left or "
                        "--rig cam0:60-90cm='near/left*.jpg'"),
    (("--rig", f"cam0={DATA}/left*.jpg", "--rig", f"cam0={DATA}/right*.jpg"),
     "--rig gives cam0 (rig) twice: one folder or glob per camera and session"),
    (("--rig", f"cam0={DATA}/left*.jpg", "--rig", "cam1=/nonexistent/*.png"),
     "camera cam1 (rig): no image files at '/nonexistent/*.png'"),
    (("--rig", f"cam0={DATA}/left*.jpg"), "a rig has 2 to 8 cameras, got 1"),
    (("--rig", f"cam0={DATA}/left01.jpg", "--rig", f"cam1={DATA}/left01.jpg"),
     f"{DATA}/left01.jpg (cam1) is the same photo as {DATA}/left01.jpg (cam0): each camera's folder must hold "
     "that camera's own images"),
])
def test_a_wrong_rig_spec_gets_one_line_and_exit_2(extra, message, tmp_path):
    proc = camsensor("analyze", *BOARD, *extra, "--out", tmp_path / "m.json")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == f"camsensor: error: {message}"
