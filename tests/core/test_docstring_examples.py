"""The public core API's docstrings: numpydoc sections with references, and Examples that run as
doctests, so they cannot rot.

Oracle: each example's printed output, written by hand from the documented behaviour
(e.g. the paper's camera, the hand-computed Geary case of test_normality.py).
"""

import doctest

import pytest

from camsensor.core import (analysis, board, calibration, detection, groups, health_check, normality, range_model,
                            sensor_model, slam)

PUBLIC_API = [
    (analysis, "run_analysis"),
    (sensor_model, "load_model"),
    (calibration, "calibrate"),
    (normality, "geary"),
    (range_model, "fit_range_model"),
    (detection, "detect_bytes"),
    (groups, "parse_range_tag"),
    (board.BoardSpec, "parse"),
]
# what docs/python.md documents as the way in: every one says what it takes, gives and cites
DOCUMENTED = PUBLIC_API + [
    (sensor_model, "export_model"), (health_check, "check_camera"),
    (slam, "run_experiment"), *((sensor_model.SensorModel, m) for m in ("project", "sigma_px", "R", "R_for_point",
                                                                         "detector_sigma_px")),
]


@pytest.mark.parametrize("owner, name", DOCUMENTED, ids=[n for _, n in DOCUMENTED])
def test_public_function_has_numpydoc_sections_with_references(owner, name):
    doc = getattr(owner, name).__doc__ or ""
    lines = [line.strip() for line in doc.splitlines()]
    for section in ("Parameters", "Returns", "References"):
        assert section in lines and lines[lines.index(section) + 1] == "-" * len(section), (name, section)
    refs = lines[lines.index("References") + 2:]
    assert refs and refs[0].startswith(".. [1] "), (name, "the References section starts with .. [1]")


@pytest.mark.parametrize("module, name", PUBLIC_API, ids=[n for _, n in PUBLIC_API])
def test_docstring_example_runs(module, name):
    func = getattr(module, name)
    tests = doctest.DocTestFinder(recurse=False).find(func, name, globs={})
    assert tests and tests[0].examples, f"{name} has no >>> example"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} doctest lines of {name} failed (output above)"
