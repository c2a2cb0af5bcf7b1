"""camsensor's corners against the alternative refinements on every real set in tests/data.

Oracle: cv2.calibrateCamera (independent of camsensor), FIX_ASPECT_RATIO (+ RATIONAL_MODEL for
the GoPro set, as in its reference calibration), fitted to each refinement's corners on the
same images from the same start corners; lower residual sigma = more accurate corners. The
alternatives: cv2.cornerSubPix with full windows 3x3 .. 15x15 (winSize (1, 1) .. (7, 7); OpenCV's
winSize is the half-size) and the bare saddle fit with window half-sizes 0.15 .. 0.3 of the
smallest corner spacing. Tolerance: none: camsensor's sigma, per axis, no higher than the best
alternative's on that axis on every set (closest on the ChArUco set: 0.23785 against 0.23791 px
on u for the bare fit in a 0.15 window).
"""


import pytest

from bench_corner_accuracy import accuracy_table, real_sets   # bench/bench_corner_accuracy.py


@pytest.fixture(scope="module")
def table():
    return accuracy_table(halves=range(1, 8), fractions=(0.15, 0.2, 0.25, 0.3), with_sb=False)


@pytest.mark.slow
@pytest.mark.parametrize("label", [s[0] for s in real_sets()])
def test_camsensor_corners_at_least_as_accurate_as_the_best_alternative(table, label):
    rows = {name: (su, sv) for lab, name, su, sv, *_ in table if lab == label}
    ours = rows.pop("camsensor")
    rows.pop("unrefined")
    assert len(rows) == 7 + 4
    for axis in (0, 1):
        best_name, best = min(((n, s[axis]) for n, s in rows.items()), key=lambda x: x[1])
        assert ours[axis] <= best, (label, "uv"[axis], ours[axis], best_name, best)
