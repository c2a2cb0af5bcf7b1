"""core/failure_kinds.py: every reason the pipeline writes falls in one kind, named by one phrase."""

from __future__ import annotations

import pytest

from camsensor.core.failure_kinds import PHRASES, failure_kind, failure_text

# Reasons as core/detection.py, core/decode.py, core/analysis.py and store/ingest.py write them.
REASONS = [
    ("no chessboard of 9x6 inner corners found (board not fully in view, blurred, too small or too oblique?)", "no_board"),
    ("no chessboard of 9x6 inner corners found, though chessboard squares are visible: check the board size", "no_board"),
    ("ChArUco board 5x7 not found: 3 corners identified, at least 4 needed", "no_board"),
    ("image of 20x20 px is too small to hold a board", "no_board"),
    ("board found but its corners could not be refined (sb detector)", "board_unusable"),
    ("ChArUco board found but its corners could not be refined", "board_unusable"),
    ("board of 9x6 found by the partial-board search only; its corners are too close to the image border", "board_unusable"),
    ("board leaves the image border at the left; 30 of 54 corners visible; its corners could not be refined", "board_unusable"),
    ("not a readable image (PNG/JPEG/TIFF/BMP expected)", "unreadable"),
    ("not an image (PNG, JPEG, TIFF, BMP or PGM/PPM expected)", "unreadable"),
    ("cannot read the stored file (No such file or directory)", "unreadable"),
    ("file is 60 MB, the limit is 50 MB (CAMSENSOR_MAX_UPLOAD_MB)", "too_large"),
    ("same content as 'a.png' (image 3) already in this session", "duplicate"),
    ("only 3 corners given; at least 4 needed", "too_few_corners"),
    ("only 5 corners found (need at least 6)", "too_few_corners"),
    ("image size 320x240 differs from the other images' 640x480; one analysis calibrates one camera", "other_size"),
]


@pytest.mark.parametrize("reason, kind", REASONS)
def test_each_reason_has_its_kind(reason, kind):
    assert failure_kind(reason) == kind


def test_the_text_names_the_kind_once():
    assert failure_text("only 3 corners given; at least 4 needed") == "too few corners: only 3 corners given; at least 4 needed"
    assert failure_text("not a readable image (PNG/JPEG/TIFF/BMP expected)") == "not a readable image (PNG/JPEG/TIFF/BMP expected)"
    assert failure_text(None) == PHRASES["other"] and failure_kind("something new") == "other"
