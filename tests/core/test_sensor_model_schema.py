"""The sensor-model file as a contract: every document the pipeline produces validates against the
JSON Schema (oracle: the `jsonschema` library's Draft 2020-12 validator), the schema rejects broken
documents, and R(r) evaluated from the JSON text alone, by an evaluator written here from
docs/sensor-model.md, equals SensorModel.R (oracle: independent implementation, 1e-12 px^2)."""

import ast
import json
import math
import operator
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from camsensor.core.export_formats import FORMATS, export_text
from camsensor.core.exports.estimator_formats import FORMATS as ALL_FORMATS, export_files, export_support
from camsensor.core.range_model import RangeModel
from camsensor.core.sensor_model import _range_model_section, load_model
from pipeline_helpers import pipeline_model
from camsensor.core.sensor_model_schema import (PIXEL_CONVENTION, RANGE_FORM_EXPRESSIONS, sensor_model_schema,
                                                validate_sensor_model)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "sensor-model.md"
EXPORT_DOCS = DOCS.with_name("exports.md")
PIPELINE_MODELS = ("paper", "opencv5", "radtan", "rational", "fisheye")   # every camera model


@pytest.fixture(scope="module")
def produced():
    return {m: pipeline_model(m) for m in PIPELINE_MODELS}


def test_the_schema_is_valid_draft_2020_12():
    schema = sensor_model_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    assert sensor_model_schema() is not sensor_model_schema()   # callers get a copy they may change


@pytest.mark.parametrize("model", list(PIPELINE_MODELS))
def test_every_produced_model_validates_and_exports(produced, model):
    doc = produced[model]
    assert doc["camera"]["model"] == model
    validate_sensor_model(doc)
    validate_sensor_model(json.loads(export_text(doc, "json")[1]))   # and after the JSON round trip
    assert doc["pixel_convention"] == PIXEL_CONVENTION
    rm = doc["range_model"]
    assert rm["evaluation"]["expression"] == RANGE_FORM_EXPRESSIONS[rm["form"]][0]
    # every format export_support allows writes; every one it refuses raises with that reason
    for fmt, why in export_support(doc).items():
        if why is None:
            assert all(export_files(doc, fmt).values())
        else:
            with pytest.raises(ValueError, match="calibrate with the"):
                export_files(doc, fmt)


def _errors(doc) -> list[str]:
    with pytest.raises(ValueError) as exc:
        validate_sensor_model(doc)
    return str(exc.value).splitlines()[1:]


def test_the_schema_rejects_broken_documents(produced):
    doc = json.loads(json.dumps(produced["opencv5"]))
    bad = json.loads(json.dumps(doc))
    del bad["camera"]["distortion"]["k3"]
    assert any("camera/distortion: 'k3' is a required property" in e for e in _errors(bad))
    bad = json.loads(json.dumps(doc))
    bad["camera"]["distortion"]["k4"] = 0.0            # opencv5 has no k4
    assert any("camera/distortion" in e and "k4" in e for e in _errors(bad))
    bad = json.loads(json.dumps(doc))
    bad["range_model"]["form"] = "quadratic"            # its params are the linear form's
    assert any("c2_px_per_m2" in e for e in _errors(bad))
    bad = json.loads(json.dumps(doc))
    bad["range_model"]["floor_px"] = 0.0
    assert any("range_model/floor_px" in e for e in _errors(bad))
    bad = json.loads(json.dumps(doc))
    bad["schema"] = "camsensor.sensor_model/2"
    assert any(e.strip().startswith("schema:") for e in _errors(bad))
    bad = json.loads(json.dumps(doc))
    bad["camera"]["fx"] = "534"
    assert any("camera/fx" in e for e in _errors(bad))


OPTIONAL_KEYS = {  # keys other parts of camsensor add to the document; the schema accepts them typed
    ("calibration", "converged"): (True, "yes"),
    ("calibration", "iterations"): (12, 1.5),
    ("calibration", "board_warp_mm"): ({"x": 0.1, "y": -0.2, "x_std": 0.01, "y_std": 0.02}, {"x": "0.1"}),
    ("calibration", "systematic_fraction"): (0.12, "12%"),
    ("range_model", "ci95_method"): ("bootstrap over images", 3),
    ("range_model", "selection"): ("AIC", ["AIC"]),
    ("validation",): ({"method": "k-fold by image", "k": 5, "seed": 1, "coverage95": 0.94, "mean_nis": 2.1,
                       "groups": [{"label": "60-90cm", "n": 540, "coverage95": 0.95, "mean_nis": 2.0}],
                       "intrinsics": {"fx": {"fold_spread": 0.5, "reported_std": 0.4}}},
                      {"k": "five"}),
    ("projection_uncertainty",): ({"grid": [], "max_px": 0.2}, [0.2]),
    ("provenance", "inputs", "options", "fix"): (["cx", "cy"], "cx"),
    ("provenance", "inputs", "options", "board_warp"): (True, "on"),
}


def _put(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


@pytest.mark.parametrize("path", list(OPTIONAL_KEYS), ids=[".".join(p) for p in OPTIONAL_KEYS])
def test_optional_keys_are_accepted_with_their_types(produced, path):
    good, wrong = OPTIONAL_KEYS[path]
    doc = json.loads(json.dumps(produced["paper"]))
    _put(doc, path, good)
    validate_sensor_model(doc)
    _put(doc, path, wrong)
    assert _errors(doc)


def test_per_image_and_per_group_optional_keys(produced):
    doc = json.loads(json.dumps(produced["paper"]))
    doc["calibration"]["images"][0]["systematic_fraction"] = 0.3
    doc["groups"][0]["random_sigma_px"] = [0.3, 0.31]
    doc["groups"][0]["sigma_ci95_px"] = [0.28, 0.33]
    validate_sensor_model(doc)
    doc["groups"][0]["sigma_ci95_px"] = [0.28]
    assert any("sigma_ci95_px" in e for e in _errors(doc))


def test_the_schema_data_agrees_with_the_code():
    from camsensor.core import camera, range_model, sensor_model_schema as sms

    assert sms.CAMERA_DISTORTION is camera.MODELS   # one table (camera_models.py), not a copy
    assert set(RANGE_FORM_EXPRESSIONS) == set(range_model.FORMS)
    for form, (_, units) in RANGE_FORM_EXPRESSIONS.items():
        assert tuple(units) == range_model._FORMS[form][0]


# ------------------------------------------------- R(r) from the JSON text alone (docs/sensor-model.md)

# The formulas as docs/sensor-model.md states them, typed in by hand (not read from the file).
DOC_FORMS = {
    "constant": lambda p, r: p["c0_px"],
    "inverse": lambda p, r: p["c0_px"] + p["c1_px_m"] / r,
    "linear": lambda p, r: p["a_px_per_m"] * r + p["b_px"],
    "quadratic": lambda p, r: p["c0_px"] + p["c1_px_per_m"] * r + p["c2_px_per_m2"] * r * r,
}


def R_from_json(text: str, range_m: float) -> list[list[float]]:
    """docs/sensor-model.md, "Evaluating R(r)": clamp, evaluate the form, floor, square."""
    rm = json.loads(text)["range_model"]
    lo, hi = rm["valid_range_m"]
    r = min(max(range_m, lo), hi)
    sigma = max(DOC_FORMS[rm["form"]](rm["params"], r), rm["floor_px"])
    return [[sigma * sigma, 0.0], [0.0, sigma * sigma]]


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def eval_expression(expression: str, names: dict[str, float]) -> float:
    """The file's evaluation.expression: + - * / on names and numbers, nothing else."""
    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, ast.Name):
            return names[node.id]
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        raise AssertionError(f"not plain arithmetic: {ast.dump(node)}")
    return ev(ast.parse(expression, mode="eval"))


@pytest.mark.parametrize("form,params", [
    ("constant", {"c0_px": 0.31}),
    ("inverse", {"c0_px": 0.12, "c1_px_m": 0.21}),
    ("linear", {"a_px_per_m": -0.31, "b_px": 0.3671}),        # the paper's fit: reaches the floor at 1.18 m
    ("quadratic", {"c0_px": 0.9, "c1_px_per_m": -1.1, "c2_px_per_m2": 0.45}),
])
def test_R_from_the_json_alone_equals_SensorModel_R(produced, form, params):
    doc = json.loads(json.dumps(produced["paper"]))
    doc["range_model"] = _range_model_section(RangeModel.from_params(form, params, (0.6, 1.5), floor_px=0.05))
    validate_sensor_model(doc)
    text = export_text(doc, "json")[1]
    model = load_model(json.loads(text))
    ranges = [0.05, 0.3, 0.6, 0.75, 1.0, 1.18, 1.3, 1.5, 2.0, 25.0]   # inside, at the edges, outside
    for r in ranges:
        assert np.allclose(model.R(r), R_from_json(text, r), rtol=0, atol=1e-12), r
        # and the expression string in the file says the same before the floor
        rm = json.loads(text)["range_model"]
        rc = min(max(r, rm["valid_range_m"][0]), rm["valid_range_m"][1])
        raw = eval_expression(rm["evaluation"]["expression"], {**rm["params"], "r": rc})
        assert math.isclose(max(raw, rm["floor_px"]) ** 2, model.R(r)[0, 0], rel_tol=0, abs_tol=1e-12)
    if form == "linear":   # the floor is really exercised: 0.3671 - 0.31 * 1.5 < 0.05
        assert R_from_json(text, 1.5)[0][0] == 0.05 ** 2


def test_R_of_a_produced_model_from_the_json_alone(produced):
    for model in PIPELINE_MODELS:
        text = export_text(produced[model], "json")[1]
        loaded = load_model(json.loads(text))
        for r in np.linspace(0.2, 3.0, 29):
            assert np.allclose(loaded.R(float(r)), R_from_json(text, float(r)), rtol=0, atol=1e-12)


def test_the_documentation_states_each_formula_and_the_rules():
    text = DOCS.read_text(encoding="utf-8")
    for form, (expression, _) in RANGE_FORM_EXPRESSIONS.items():
        assert f"`{form}`" in text and expression in text, form
    for phrase in ("min(max(range_m, valid_range_m[0]), valid_range_m[1])", "max(", "floor_px",
                   "pixel_convention", "sensor_model_schema()"):
        assert phrase in text, phrase


def test_every_format_is_listed_in_the_documentation():
    text = EXPORT_DOCS.read_text(encoding="utf-8")
    for fmt in ALL_FORMATS:
        assert f"`{fmt}`" in text, fmt


@pytest.mark.parametrize("fmt", [f for f in FORMATS if f != "json"])
def test_loading_an_export_says_what_load_model_reads(produced, tmp_path, fmt):
    doc = produced[next(m for m in PIPELINE_MODELS if export_support(produced[m])[fmt] is None)]
    path = tmp_path / f"model{export_text(doc, fmt)[0]}"
    path.write_text(export_text(doc, fmt)[1])
    with pytest.raises(ValueError, match=r"is not valid JSON .*looks like one of the ROS, OpenCV, ORB-SLAM3, Kalibr or mrcal exports"):
        load_model(path)
    plain = tmp_path / "broken.json"
    plain.write_text('{"schema": ')        # plain broken JSON gets no such hint
    with pytest.raises(ValueError, match=r"is not valid JSON \(Expecting value at line 1\)$"):
        load_model(plain)
