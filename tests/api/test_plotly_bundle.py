"""Which plotly.js the dashboard serves (camsensor/vendor.py): the slim bundle of the wheel's plotly.js
version when scripts/build_plotly.sh built it (setup.sh, the Docker image), else the wheel's full bundle; CAMSENSOR_PLOTLY_JS forces one."""

import pytest

from camsensor.vendor import bundle_version, plotly_bundle, slim_name, wheel_bundle

CARTESIAN_BANNER = "/**\n* plotly.js (cartesian - minified) v{}\n* Copyright 2012-2026, Plotly, Inc.\n*/\nwindow.Plotly={{}};\n"
# the first lines of the bundle scripts/build_plotly.sh builds (tests/house/test_docker_image.py reads them from the script)
SLIM_BANNER = ("//# allFunctionsCalledOnLoad\n/** plotly.js (camsensor: scatter, bar, heatmap - minified) v{}; built from the "
               "plotly.js package with esbuild 0.28.2 by scripts/setup.sh */\nvar Plotly=(()=>{{}})();\n")


def test_banner_versions(tmp_path):
    assert bundle_version(wheel_bundle())   # the wheel's bundle names its version
    f = tmp_path / "p.js"
    f.write_text(CARTESIAN_BANNER.format("9.8.7"))   # the official dist bundles' banner
    assert bundle_version(f) == "9.8.7"
    f.write_text(SLIM_BANNER.format("9.8.6"))
    assert bundle_version(f) == "9.8.6"
    f.write_text("no banner")
    assert bundle_version(f) is None


def test_slim_when_present_and_of_the_wheels_version(tmp_path):
    version = bundle_version(wheel_bundle())
    assert plotly_bundle(tmp_path, environ={}).path == wheel_bundle()          # nothing built: the full bundle
    (tmp_path / "vendor").mkdir()
    small = tmp_path / "vendor" / slim_name(version)
    small.write_text(SLIM_BANNER.format("0.0.1"))                               # wrong version inside: not used
    assert plotly_bundle(tmp_path, environ={}).kind == "full"
    small.write_text(SLIM_BANNER.format(version))
    b = plotly_bundle(tmp_path, environ={})
    assert (b.path, b.kind, b.version) == (small, "slim", version)


def test_forced_path(tmp_path):
    f = tmp_path / "mine.js"
    f.write_text(CARTESIAN_BANNER.format("1.2.3"))
    b = plotly_bundle(tmp_path, environ={"CAMSENSOR_PLOTLY_JS": str(f)})
    assert (b.path, b.kind, b.version) == (f, "forced", "1.2.3")
    with pytest.raises(ValueError, match="CAMSENSOR_PLOTLY_JS"):
        plotly_bundle(tmp_path, environ={"CAMSENSOR_PLOTLY_JS": str(tmp_path / "missing.js")})


def test_the_server_serves_the_chosen_bundle(make_client, tmp_path):
    frontend = tmp_path / "frontend"
    (frontend / "vendor").mkdir(parents=True)
    (frontend / "index.html").write_text("<!doctype html><title>dash</title>")
    version = bundle_version(wheel_bundle())
    small = frontend / "vendor" / slim_name(version)
    small.write_text(SLIM_BANNER.format(version))
    with make_client(frontend_dir=frontend) as client:
        r = client.get("/static/vendor/plotly.min.js", headers={"Accept-Encoding": "gzip"})
        assert r.status_code == 200 and r.text == small.read_text()
        assert r.headers["x-plotly-bundle"] == f"slim {version}"
    small.unlink()
    with make_client(frontend_dir=frontend) as client:
        r = client.get("/static/vendor/plotly.min.js")
        assert r.content == wheel_bundle().read_bytes() and r.headers["x-plotly-bundle"] == f"full {version}"
