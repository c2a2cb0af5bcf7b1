"""The command line, run as a user runs it: real processes, real files, exit codes and messages."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camsensor import load_model
from camsensor.core.sensor_model_schema import validate_sensor_model

DATA = Path(__file__).parent / "data" / "opencv_left_right"
LEFT = sorted(DATA.glob("left*.jpg"))


def camsensor(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "camsensor.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def assert_one_line_error(proc, message):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == f"camsensor: error: {message}"


@pytest.fixture(scope="module")
def left_session(tmp_path_factory):
    """The 13 OpenCV left images plus a zero-byte file and a text file named .png."""
    folder = tmp_path_factory.mktemp("left")
    for p in LEFT:
        shutil.copy(p, folder / p.name)
    (folder / "empty.png").write_bytes(b"")
    (folder / "notes.png").write_text("not an image")
    return folder


def test_analyze_real_images_end_to_end(left_session, tmp_path):
    out = tmp_path / "model.json"
    proc = camsensor("analyze", "--board", "chessboard:9x6:25", "--session", f"left={left_session}",
                     "--fix-aspect-ratio", "--out", out, "--report", tmp_path / "report.html")
    assert proc.returncode == 0, proc.stderr
    # progress on stderr, the summary table on stdout
    assert "[detect]" in proc.stderr and "[calibrate]" in proc.stderr
    assert "empty.png: " in proc.stderr and "notes.png: " in proc.stderr
    assert "13 images used, 2 rejected" in proc.stdout
    assert "sigma(range) fit" in proc.stdout and "Geary u" in proc.stdout
    validate_sensor_model(json.loads(out.read_text()))   # the written file honours the published schema
    model = load_model(out)
    # oracle: OpenCV's published left_intrinsics.yml (fx = fy = 535.9, cx = 342.3, cy = 235.6);
    # our corners differ from OpenCV's sample (docs/corners.md), so a 1% tolerance here;
    # the 0.5 px reproduction under OpenCV's own corner settings is tests/core/test_calibration.py
    assert model.camera.fx == pytest.approx(535.9, rel=0.01) and model.camera.fx == model.camera.fy
    assert model.camera.cx == pytest.approx(342.3, abs=3) and model.camera.cy == pytest.approx(235.6, abs=3)
    rejected = {i["name"]: i["reason"] for i in model.document["calibration"]["images"] if not i["used"]}
    assert set(rejected) == {"empty.png", "notes.png"}
    assert "<html" in (tmp_path / "report.html").read_text()[:500].lower()


@pytest.mark.parametrize("fmt, marker", [("ros", "distortion_model: plumb_bob"), ("orbslam3", "Camera.type"),
                                         ("opencv", "%YAML:1.0"), ("kalibr", "cam0:")])
def test_analyze_writes_slam_formats(fmt, marker, tmp_path):
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    out = tmp_path / f"model-{fmt}.yaml"
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--format", fmt, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert marker in out.read_text()


def test_detector_noise_on_real_images(left_session, tmp_path):
    """--detector-noise on OpenCV's left images: the model carries the section (schema-valid), the
    summary prints it beside the corners, and the estimator exports take KLT's sigma from it."""
    out = tmp_path / "model.json"
    proc = camsensor("analyze", "--board", "chessboard:9x6:25", "--session", f"left={left_session}",
                     "--fix-aspect-ratio", "--folds", "0", "--detector-noise", "klt,orb", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "[detector noise]" in proc.stderr
    doc = json.loads(out.read_text())
    validate_sensor_model(doc)
    section = doc["detector_noise"]
    assert set(section["detectors"]) == {"orb", "klt"} and section["n_images"] == 13
    assert [row["level"] for row in section["detectors"]["orb"]["levels"]] == list(range(8))
    klt = section["detectors"]["klt"]
    # the bands partition the keypoints; every image but one pair's partner contributes tracks
    assert sum(b["n"] for b in klt["bands"]) == klt["n"] > 500 and klt["n_images"] >= 12
    assert "front-end feature noise" in proc.stdout and "checkerboard corners" in proc.stdout
    from camsensor.core.exports.constant_sigma import constant_sigma
    assert constant_sigma(doc, detector="klt").sigma_px == max(b["sigma_px"] for b in klt["bands"])
    # a corners file has no pixels: the section says so, the run goes on
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--detector-noise", "fast",
                     "--out", tmp_path / "m.json", "--quiet")
    assert proc.returncode == 0 and "warning: detector noise not measured" in proc.stdout
    proc = camsensor("analyze", "--corners", corners, "--detector-noise", "surf", "--out", tmp_path / "m.json")
    assert_one_line_error(proc, "unknown detector 'surf': use one or more of orb, fast, klt, sift (comma-separated)")


def test_analyze_writes_an_estimators_files_into_the_out_folder(tmp_path):
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    out = tmp_path / "openvins"
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--format", "openvins", "--out", out,
                     "--working-range-m", "1.1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["estimator_config.yaml", "kalibr_imucam_chain.yaml"]
    assert "working range 1.1 m" in (out / "estimator_config.yaml").read_text()
    assert f"wrote {out}/ (estimator_config.yaml, kalibr_imucam_chain.yaml)" in proc.stdout
    # --out naming an existing file, and a bad working range, are refused before the analysis
    (tmp_path / "file.txt").write_text("x")
    proc = camsensor("analyze", "--corners", corners, "--format", "kimera", "--out", tmp_path / "file.txt")
    assert_one_line_error(proc, f"--format kimera writes several files: --out {tmp_path / 'file.txt'} must be a "
                                "folder, and it is a file")
    proc = camsensor("analyze", "--corners", corners, "--format", "vins", "--out", out, "--working-range-m", "-2")
    assert_one_line_error(proc, "the working range must be a positive distance in metres, got -2.0")


def _corners_doc():
    """A pre-detected corner file (docs/cli.md) from the synthetic generator at three ranges."""
    from camsensor.core.synthetic import DEMO_BOARD, default_camera, noisy_corners, project_corners, random_poses

    rng = np.random.default_rng(5)
    camera = default_camera("paper")
    images = []
    for label, band in (("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5))):
        for i, T in enumerate(random_poses(DEMO_BOARD, camera, band, 6, rng)):
            exact, ids, pts = project_corners(camera, DEMO_BOARD, T)
            noisy = noisy_corners(exact, np.linalg.norm(pts, axis=1), lambda r: 0.76 - 0.45 * r, rng)
            entry = {"name": f"{label}-{i}.png", "session": label, "corners_px": noisy.tolist()}
            if i % 2:   # ids may be given or omitted when all corners are present in order
                entry["ids"] = ids.tolist()
            images.append(entry)
    return {"image_size_px": [640, 480], "board": {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 20},
            "images": images}


def test_analyze_from_corners_file_recovers_three_range_groups(tmp_path):
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--out", tmp_path / "m.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "m.json").read_text())
    tags = [g for g in doc["groups"] if g["source"] == "tag"]
    assert [g["label"] for g in tags] == ["60-90cm", "90-120cm", "120-150cm"]
    assert tags[0]["range_m"] == pytest.approx([0.6, 0.9])
    # sigma falls with range, as drawn (0.76 - 0.45 r)
    assert tags[0]["noise_sigma_px"][0] > tags[1]["noise_sigma_px"][0] > tags[2]["noise_sigma_px"][0]


@pytest.mark.parametrize("args, message", [
    (["--board", "chessboard:9x6", "--session", "left=X"],
     "cannot read board 'chessboard:9x6': use chessboard:COLSxROWS:SQUARE_MM (inner corners, e.g. "
     "chessboard:9x6:25) or charuco:SQUARESXxSQUARESY:SQUARE_MM:MARKER_MM:DICT (e.g. charuco:18x9:20:15:DICT_4X4_250)"),
    (["--board", "chessboard:1x6:25", "--session", "left=X"],
     "a board needs at least 2 x 2 inner corners; got 1 x 6"),
    (["--board", "chessboard:9x6:25", "--session", "left=/nonexistent/folder"],
     "session left: no image files at '/nonexistent/folder'"),
    (["--board", "chessboard:9x6:25", "--session", "90-60cm=DATA"],
     "range '90-60cm': the near limit must be smaller than the far limit"),
    (["--board", "chessboard:9x6:25", "--session=-10-5cm=DATA"],  # '=' form: argparse sees no option
     "range tag '-10-5cm' cannot be negative: write it like 60-90cm or 0.6-0.9m"),
    (["--board", "chessboard:9x6:25", "--session", "left"],
     "--session 'left': write LABEL=PATH, e.g. --session 60-90cm=photos/near"),
    (["--session", "left=DATA"], "--board is required with --session (e.g. --board chessboard:9x6:25)"),
    (["--board", "chessboard:9x6:25", "--session", "left=DATA", "--model", "opencv5", "--range-bins", "a,b"],
     "--range-bins 'a,b': use auto, a count, or edges in metres like 0.6,0.9,1.2"),
])
def test_bad_input_gets_one_line_and_exit_2(args, message, tmp_path):
    args = [str(DATA) if a == "DATA" else a.replace("DATA", str(DATA)) for a in args]
    proc = camsensor("analyze", *args, "--out", tmp_path / "m.json")
    assert_one_line_error(proc, message)
    assert not (tmp_path / "m.json").exists()


def test_wrong_grid_size_explains_every_image(left_session, tmp_path):
    proc = camsensor("analyze", "--board", "chessboard:8x6:25", "--session", f"left={left_session}",
                     "--out", tmp_path / "m.json")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    # a 9x6 board asked for as 8x6 must never be taken for a part of itself, and the board's real
    # size is measured in every image (oracle: the set's documented 9x6, tests/data/README.md)
    assert last.startswith("camsensor: error: the board has about 9x6 inner corners, not 8x6: 13 of "), last


def test_unwritable_output_and_broken_corners_file(tmp_path):
    proc = camsensor("analyze", "--board", "chessboard:9x6:25", "--session", f"left={DATA}",
                     "--out", tmp_path / "missing" / "m.json")
    assert_one_line_error(proc, f"cannot write {tmp_path / 'missing' / 'm.json'}: folder "
                                f"{tmp_path / 'missing'} does not exist")
    broken = tmp_path / "c.json"
    broken.write_text("{not json")
    proc = camsensor("analyze", "--corners", broken, "--out", tmp_path / "m.json")
    assert proc.returncode == 2 and proc.stderr.startswith(f"camsensor: error: {broken} is not valid JSON")


def test_demo_writes_three_sessions_and_refuses_a_full_folder(tmp_path):
    out = tmp_path / "demo"
    proc = camsensor("demo", out, "--images-per-session", "3")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["120-150cm", "60-90cm", "90-120cm", "truth.json"]
    assert len(list((out / "60-90cm").glob("*.png"))) == 3
    assert "camsensor analyze --board chessboard:9x6:20" in proc.stdout
    assert_one_line_error(camsensor("demo", out), f"{out} exists and is not empty; choose a new folder")


def test_summary_opens_with_the_verdict_and_a_forced_form_says_so(tmp_path):
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--out", tmp_path / "m.json", "--quiet",
                     "--range-form", "constant")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    doc = json.loads((tmp_path / "m.json").read_text())
    assert lines[0] == f"verdict: {doc['trust']['verdict'].upper()}"
    assert any(line.startswith("next step: ") for line in lines[:6])
    # the forced form is the file's form, and every place says it was forced
    assert doc["range_model"]["form"] == "constant" and doc["range_model"]["fit"]["forced"]
    assert "sigma(range) fit (constant, forced)" in proc.stdout
    auto = camsensor("analyze", "--corners", corners, "--model", "paper", "--out", tmp_path / "a.json", "--quiet")
    chosen = json.loads((tmp_path / "a.json").read_text())["range_model"]
    assert chosen["form"] == chosen["fit"]["preferred_form"] and chosen["fit"]["form_choice"] == "QAIC"
    assert f"sigma(range) fit ({chosen['form']}, chosen by QAIC)" in auto.stdout
    # std: the told one, the per-corner std beside it
    assert "per-corner" in proc.stdout and doc["camera"]["std_per_corner"]


def test_check_passes_the_same_camera_and_fails_another(left_session, tmp_path):
    out = tmp_path / "left.json"
    proc = camsensor("analyze", "--board", "chessboard:9x6:25", "--session", f"left={left_session}",
                     "--model", "radtan", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    same = camsensor("check", "--model", out, "--session", left_session, "--quiet", "--out", tmp_path / "c.json")
    assert same.returncode == 0, same.stdout + same.stderr
    assert same.stdout.splitlines()[0].startswith("verdict: ") and "POOR" not in same.stdout.splitlines()[0]
    assert json.loads((tmp_path / "c.json").read_text())["schema"] == "camsensor.check/1"
    right = tmp_path / "right"
    right.mkdir()
    for p in sorted(LEFT[0].parent.glob("right*.jpg")):
        shutil.copy(p, right / p.name)
    other = camsensor("check", "--model", out, "--session", right, "--quiet")   # the board from the model
    assert other.returncode == 1 and other.stdout.startswith("verdict: POOR"), other.stdout + other.stderr
    assert "next step: " in other.stdout and "intrinsics' drift from 13 images: chi2" in other.stdout and "  focal length: " in other.stdout
    missing = camsensor("check", "--model", out, "--session", tmp_path / "nothing-here")
    assert_one_line_error(missing, f"no image files at {str(tmp_path / 'nothing-here')!r}")


def test_python_m_camsensor_is_the_command_and_profiles(tmp_path):
    """`python -m camsensor` runs the CLI, and under cProfile the command exits the ordinary way,
    so the profile is printed (the fast os._exit would swallow it). Oracle: cProfile's own
    report header and the CLI's entry point listed in it."""
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(_corners_doc()))
    version = subprocess.run([sys.executable, "-m", "camsensor", "--version"], capture_output=True, text=True)
    assert version.returncode == 0 and version.stdout.startswith("camsensor "), version
    proc = subprocess.run([sys.executable, "-m", "cProfile", "-s", "cumulative", "-m", "camsensor", "analyze",
                           "--corners", str(corners), "--model", "paper", "--out", str(tmp_path / "m.json"),
                           "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "m.json").exists()
    assert "function calls" in proc.stdout and "cmd_analyze" in proc.stdout, proc.stdout[-2000:]


def test_fast_exit_only_when_nothing_watches():
    from camsensor.cli import observed

    monitoring = getattr(sys, "monitoring", None)
    if monitoring is not None and any(monitoring.get_tool(tool) is not None for tool in range(6)):
        pytest.skip("a sys.monitoring tool (coverage, a profiler) watches this test run")
    previous = sys.gettrace()
    sys.settrace(None)
    try:
        assert not observed()
        sys.setprofile(lambda *args: None)
        try:
            assert observed()
        finally:
            sys.setprofile(None)
    finally:
        sys.settrace(previous)


def test_quiet_run_ends_with_the_images_not_used_the_verdict_and_the_next_step(tmp_path):
    doc = _corners_doc()
    doc["images"].append({"name": "few.png", "session": "60-90cm", "corners_px": doc["images"][0]["corners_px"][:3],
                          "ids": [0, 1, 2]})
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps(doc))
    proc = camsensor("analyze", "--corners", corners, "--model", "paper", "--out", tmp_path / "m.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""   # --quiet: no progress
    model = json.loads((tmp_path / "m.json").read_text())
    tail = proc.stdout.rstrip("\n").splitlines()[-4:]
    # the rejected image by name with its kind in core/failure_kinds.py's words, then the verdict and the step
    assert tail[0] == "1 image not used:"
    assert tail[1].startswith("  few.png: too few corners: only 3 corners given")
    assert tail[2] == f"verdict: {model['trust']['verdict'].upper()}"
    assert tail[3] == f"next step: {model['trust']['next_step']}" and len(tail[3]) > len("next step: ") + 10
