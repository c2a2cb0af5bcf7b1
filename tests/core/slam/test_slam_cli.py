"""`camsensor simulate` end to end with tiny runs."""

import json

import pytest

from camsensor.cli.simulate import main

METRICS = ("path_error_accum_m", "path_error_rms_m", "landmark_error_rms_m", "nees", "diverged_fraction")


def test_paper_table2_writes_required_keys(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["simulate", "--experiment", "paper-table2", "--seeds", "2", "--steps", "120",
               "--particles", "10", "--out", str(out)])
    assert rc == 0
    r = json.loads(out.read_text())
    assert set(r["settings"]) == {"accurate", "under", "over"}
    for s in r["settings"].values():
        for m in METRICS:
            assert set(s["metrics"][m]) >= {"mean", "ci95"} and len(s["metrics"][m]["ci95"]) == 2
    assert set(r["paired_differences"]) == {"under_minus_accurate", "over_minus_accurate"}
    assert r["seeds"] == [0, 1]
    assert r["config"]["filter"]["n_particles"] == 10 and r["config"]["n_steps_run"] == 120
    assert set(r["trajectories"]["settings"]) == {"accurate", "under", "over"}
    assert len(r["timeseries"]["settings"]["over"]["nees_mean"]) == len(r["timeseries"]["step"])
    assert "reference_ekf" in r
    captured = capsys.readouterr()
    assert "seed 2/2" in captured.err and "accurate" in captured.out


def test_visual_with_model_file(tmp_path):
    model = {"camera": {"fx": 600.0, "fy": 600.0, "cx": 320.0, "cy": 240.0, "image_size_px": [640, 480]},
             "range_model": {"form": "linear", "a_px_per_m": 0.1, "b_px": 0.2, "valid_range_m": [0.5, 3.0]}}
    (tmp_path / "m.json").write_text(json.dumps(model))
    out = tmp_path / "v.json"
    rc = main(["simulate", "--experiment", "visual", "--seeds", "2", "--steps", "120",
               "--model", str(tmp_path / "m.json"), "--out", str(out), "--quiet"])
    assert rc == 0
    r = json.loads(out.read_text())
    assert set(r["settings"]) == {"range_aware", "constant_mean", "under", "over"}
    assert r["config"]["sensor_model"]["valid_range_m"] == [0.5, 3.0]
    assert r["config"]["world"]["max_range_m"] == 3.0
    # the bands tile every range seen: the nearest starts at 0 (clamped observations below the
    # model's 0.5 m are in it), the farthest ends at the largest observed range
    bands = r["config"]["nis_bands_m"]
    assert bands[0][0] == 0.0 and all(bands[b][1] == bands[b + 1][0] for b in range(3))
    assert bands[3][1] >= r["config"]["observed_range_quantiles_m"][-1]


@pytest.mark.parametrize("argv,needle", [
    (["--experiment", "paper-table2", "--steps", "abc"], "--steps"),
    (["--experiment", "paper-table2", "--seeds", "0"], "--seeds"),
    (["--experiment", "paper-table2", "--model", "x.json"], "visual and front-ends only"),
    (["--experiment", "visual", "--model", "/nonexistent/m.json"], "cannot read"),
])
def test_bad_input_is_one_line_and_nonzero(tmp_path, capsys, argv, needle):
    rc = main(["simulate", *argv, "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_bad_model_content(tmp_path, capsys):
    (tmp_path / "m.json").write_text(json.dumps({"camera": {"fx": 1}, "range_model": {}}))
    rc = main(["simulate", "--experiment", "visual", "--model", str(tmp_path / "m.json"),
               "--out", str(tmp_path / "x.json")])
    assert rc == 2
    assert "sensor model" in capsys.readouterr().err
