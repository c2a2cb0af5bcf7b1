"""The bad-input corpus (corpus.CASES) through the command line, run as a user runs it:
`python -m camsensor.cli analyze ...` in a real process.

A folder mixing good and bad files analyses to exit 0 with one reason per bad image (on
stderr and in the result JSON); a run that cannot work ends with exit 2 and one line,
never a traceback, and writes no output file.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import corpus
from camsensor import handmade_images
from camsensor.core.failure_kinds import failure_kind, failure_text

TIMEOUT_S = 300
BOARD = "chessboard:9x6:20"
NO_BOARD = corpus.NO_BOARD
UNREADABLE = "not a readable image (PNG/JPEG/TIFF/BMP expected)"


def cli(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "camsensor.cli", "analyze", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=TIMEOUT_S)
    return proc.returncode, out, err


def write(folder, files: dict[str, bytes]):
    folder.mkdir(parents=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder


MIXED_BAD = {
    # file name: (content builder, the reason the analysis gives)
    "zero.jpg": (lambda: b"", f"{UNREADABLE}: the file is empty"),
    "notes.png": (lambda: corpus.TEXT_AS_PNG, UNREADABLE),
    "cut.jpg": (corpus.truncated_jpeg,
                "truncated JPEG: the file ends before the image data does (re-copy or re-export it)"),
    "cut.png": (lambda: corpus.TRUNCATED_PNG_HEADER, "damaged PNG file (cannot read the image size from its header)"),
    "bomb.png": (corpus.png_bomb, "image is 30000 x 30000 px (900.0 megapixels), the limit is 50 megapixels "
                                  "(CAMSENSOR_MAX_IMAGE_MEGAPIXELS)"),
    "deep.png": (corpus.deep_rgba_png, "image is 7000 x 7000 px 16-bit RGBA: 374 MB decoded, the limit is 256 MB "
                                       "(CAMSENSOR_MAX_DECODE_MB); reduce it (8-bit gray is enough for calibration) "
                                       "or raise the limit"),
    "wall.png": (corpus.blank_png, NO_BOARD),
    "blurred.png": (corpus.blurred_png, NO_BOARD),
    "big.png": (corpus.resized_png, "image size 800x600 differs from the other images' 640x480; one analysis "
                                    "calibrates one camera at one resolution"),
    "z-copy.png": (lambda: corpus.good_views()[0], "same content as a0.png (duplicate file)"),
    # third round: refused from bounded reads before OpenCV decodes (jpeg_scan_bomb, tiff_tile_bomb, pgm_comment_bomb)
    "scans.jpg": (corpus.jpeg_scan_bomb, "progressive JPEG with more than 100 scans (a normal one has about 10, and "
                                         "each scan decodes the whole image again): re-save it as a baseline JPEG"),
    "tile.tif": (corpus.tiff_tile_bomb, "TIFF tile of 16000 x 16000 px in a 1024 x 1024 px image: decoding it would "
                                        "allocate 977 MB for pixels the image does not have; re-save it with smaller "
                                        "tiles or as strips"),
    "comment.pgm": (corpus.pgm_comment_bomb, "damaged PGM/PPM file (its header gives no width, height and maximum "
                                             "value within its first 64 KB)"),
}
MIXED_GOOD = {
    "a0.png": lambda: corpus.good_views()[0], "a1.png": lambda: corpus.good_views()[1],
    "a2.png": lambda: corpus.good_views()[2],
    "deep16.png": corpus.png16, "alpha.png": corpus.rgba_png, "rotated-exif.jpg": corpus.exif_rotated_jpeg,
    "jpeg-named.png": lambda: corpus.jpeg(corpus.good_grays()[5]),
    "камера_标定_📷.png": lambda: corpus.good_views()[3],
    "os2.bmp": lambda: handmade_images.bmp(np.dstack([corpus.good_grays()[2]] * 3), 24, header_bytes=12),
}


@pytest.mark.slow
def test_a_folder_of_good_and_bad_files_gives_one_reason_per_bad_image(tmp_path):
    folder = write(tmp_path / "60-90cm", {**{n: make() for n, (make, _) in MIXED_BAD.items()},
                                           **{n: make() for n, make in MIXED_GOOD.items()}})
    code, out, err = finish(cli("--board", BOARD, "--model", "paper", "--session", f"60-90cm={folder}",
                                "--out", tmp_path / "m.json", "--result", tmp_path / "r.json"))
    assert code == 0, err
    assert "Traceback" not in err
    rows = {r["name"]: r for r in json.loads((tmp_path / "r.json").read_text())["images"]}
    assert {n: (r["used"], r["reason"]) for n, r in rows.items() if n in MIXED_BAD} == {
        n: (False, reason) for n, (_, reason) in MIXED_BAD.items()}
    assert all(rows[n]["used"] for n in MIXED_GOOD), {n: rows[n]["reason"] for n in MIXED_GOOD}
    for name, (_, reason) in MIXED_BAD.items():
        said = f"  {name}: {failure_text(reason)}\n"
        assert out.count(said) == 1, (name, out)   # in the closing list of images not used
        # and on stderr as it happens, when detection is what refused it (a size is judged later)
        assert err.count(said) == (0 if failure_kind(reason) == "other_size" else 1), (name, err)
    assert f"{len(MIXED_GOOD)} images used, {len(MIXED_BAD)} rejected" in out


@pytest.mark.slow
def test_runs_that_cannot_work_end_with_one_line_and_exit_2(tmp_path):
    g = corpus.good_views()
    one_pose = write(tmp_path / "one", {f"p{i}.png": d for i, d in enumerate(corpus.one_pose_views())})
    few = write(tmp_path / "few", {"a.png": g[0], "b.png": g[1], "wall.png": corpus.blank_png()})
    good = write(tmp_path / "good", {f"g{i}.png": d for i, d in enumerate(g[:4])})
    zipped = tmp_path / "photos.zip"
    zipped.write_bytes(corpus.make_zip({"a/b.png": g[0]}))
    bad_corners = tmp_path / "corners.json"
    bad_corners.write_text(json.dumps({"board": corpus.BOARD_DICT, "image_size_px": "640x480", "images": []}))
    runs = {
        "one_pose": (["--board", BOARD, "--session", f"60-90cm={one_pose}"],
                     "all images show the board at the same pose; move or tilt the board between shots"),
        "too_few_usable": (["--board", BOARD, "--session", f"60-90cm={few}"],
                           f"only 2 usable images (need at least 3): 1 x {NO_BOARD}. Add images that show the "
                           "whole board from several angles."),
        "wrong_grid": (["--board", "chessboard:8x6:20", "--session", f"60-90cm={good}"], None),
        "range_negative": (["--board", BOARD, f"--session=-10-5cm={good}"],
                           "range tag '-10-5cm' cannot be negative: write it like 60-90cm or 0.6-0.9m"),
        "range_reversed": (["--board", BOARD, "--session", f"90-60cm={good}"],
                           "range '90-60cm': the near limit must be smaller than the far limit"),
        "range_nan": (["--board", BOARD, "--session", f"nan-90cm={good}"],
                      "cannot read range tag 'nan-90cm': write it like 60-90cm or 0.6-0.9m"),
        "range_absurd": (["--board", BOARD, "--session", f"10-1000000m={good}"],
                         "range '10-1000000m' is beyond 1000 m; check the unit (cm or m)"),
        "board_one_row": (["--board", "chessboard:9x1:20", "--session", f"60-90cm={good}"],
                          "a board needs at least 2 x 2 inner corners; got 9 x 1"),
        "zip_as_session": (["--board", BOARD, "--session", f"60-90cm={zipped}"],
                           f"session 60-90cm: no image files at '{zipped}'"),
        "corners_wrong_types": (["--corners", bad_corners],
                                "image_size_px must be [width, height] in whole pixels from 1 to 1000000, got '640x480'"),
    }
    with ThreadPoolExecutor(max_workers=2) as pool:   # two at a time: a shared 2-core machine
        futures = {case: pool.submit(lambda a, c: finish(cli(*a, "--quiet", "--out", tmp_path / f"{c}.json")),
                                     args, case) for case, (args, _) in runs.items()}
        results = {case: f.result() for case, f in futures.items()}
    for case, (code, _out, err) in results.items():
        assert code == 2 and "Traceback" not in err, (case, err)
        last = err.strip().splitlines()[-1]
        expected = runs[case][1]
        if expected is None:   # wrong grid: the board's size measured in the images (the corpus renders 9x6)
            assert last.startswith("camsensor: error: the board has about 9x6 inner corners, not 8x6: "), last
        else:
            assert last == f"camsensor: error: {expected}", case
        assert len(err.strip().splitlines()) == 1, (case, err)   # --quiet: that one line only
        assert not (tmp_path / f"{case}.json").exists()


# --------------------------------------------------------------------------- third round: the outputs

def _run_quick(*args) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, "-m", "camsensor.cli", "analyze", *map(str, args)],
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    return proc.returncode, proc.stderr


def test_every_output_problem_is_one_line_before_the_work(tmp_path):
    """Each is refused before detection starts (no progress line precedes it), the inputs are
    unchanged, and nothing is left behind (no .tmp)."""
    images = write(tmp_path / "near", {f"g{i}.png": d for i, d in enumerate(corpus.good_views()[:3])})
    corners = tmp_path / "corners.json"
    corners.write_text(json.dumps({"board": corpus.BOARD_DICT, "image_size_px": [640, 480], "images": []}))
    (tmp_path / "folder").mkdir()
    (tmp_path / "a-file").write_text("x")
    session = ["--board", BOARD, "--session", f"60-90cm={images}"]
    long_name = tmp_path / ("n" * 300 + ".json")
    cases = {
        "cli_out_folder": (session + ["--out", tmp_path / "folder"],
                           f"cannot write {tmp_path / 'folder'}: it is a folder; give a file name in it"),
        "cli_report_folder": (session + ["--out", tmp_path / "m.json", "--report", tmp_path / "folder"],
                              f"cannot write {tmp_path / 'folder'}: it is a folder; give a file name in it"),
        "cli_out_unwritable": (session + ["--out", long_name], f"cannot write {long_name}: File name too long"),
        "cli_out_under_a_file": (session + ["--result", tmp_path / "a-file" / "r.json"],
                                 f"cannot write {tmp_path / 'a-file' / 'r.json'}: {tmp_path / 'a-file'} is a file, "
                                 "not a folder"),
        "cli_out_is_input": (["--corners", corners, "--out", corners],
                             f"--out {corners} is the corners file this run reads; write to another file"),
        "cli_out_is_an_image": (session + ["--report", images / "g1.png"],
                                f"--report {images / 'g1.png'} is the image this run reads; write to another file"),
        "cli_out_twice": (session + ["--out", tmp_path / "m.json", "--result", tmp_path / "m.json"],
                          f"--out and --result both name {tmp_path / 'm.json'}; give each its own file"),
    }
    before = {p: p.read_bytes() for p in (corners, *images.iterdir())}
    for case, (args, message) in cases.items():
        code, err = _run_quick(*args)
        assert (code, err) == (2, f"camsensor: error: {message}\n"), case
    assert {p: p.read_bytes() for p in before} == before
    assert not list(tmp_path.rglob("*.tmp")) and sorted(p.name for p in (tmp_path / "folder").iterdir()) == []


def test_a_corners_file_nested_100000_deep_is_one_line(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    code, err = _run_quick("--corners", deep, "--out", tmp_path / "m.json")
    assert (code, err) == (2, f"camsensor: error: {deep} nests its JSON arrays or objects too deeply to read (a "
                              "corners file is a few levels deep: see the format in docs/cli.md)\n")   # cli_corners_deep
    assert not (tmp_path / "m.json").exists()


def test_a_write_that_fails_late_leaves_the_old_file_and_no_temporary_file(tmp_path):
    """The check passed, then the target became a folder before the write (a race, a full disk ...)."""
    from camsensor.cli.output import OutputError, write_text

    target = tmp_path / "m.json"
    target.mkdir()
    with pytest.raises(OutputError, match=f"cannot write {target}: Is a directory"):
        write_text(str(target), "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"] and target.is_dir()
    kept = tmp_path / "kept.json"
    kept.write_text("old")
    write_text(str(kept), "new")
    assert kept.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["kept.json", "m.json"]
