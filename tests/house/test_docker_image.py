"""The Docker image serves the dashboard's slim plotly.js bundle where camsensor/vendor.py looks
for it. No Docker engine runs here, so this reads the Dockerfile and scripts/build_plotly.sh.

Oracle: camsensor.vendor itself (slim_name, and plotly_bundle's <frontend_dir>/vendor/)."""

from __future__ import annotations

import re
from pathlib import Path

from camsensor.vendor import slim_name

REPO = Path(__file__).resolve().parents[2]


def test_the_images_bundle_lands_where_vendor_looks():
    dockerfile = (REPO / "Dockerfile").read_text()
    frontend_dir = re.search(r"CAMSENSOR_FRONTEND_DIR=(\S+)", dockerfile).group(1)
    copied_to = re.search(r"COPY --from=plotly /out/ (\S+)", dockerfile).group(1)
    assert copied_to.rstrip("/") == f"{frontend_dir}/vendor"
    # the node stage builds into /out with the repository's script, for the wheel's version
    assert "COPY scripts/build_plotly.sh /build_plotly.sh" in dockerfile
    assert re.search(r'bash /build_plotly\.sh "\$\(cat /plotly-version\)" /out', dockerfile)
    assert "bundle_version(wheel_bundle())" in dockerfile
    # the checkout's own vendor/ stays out of the image, so the bundle is always the stage's
    assert "frontend/vendor/" in (REPO / ".dockerignore").read_text().split()


def test_build_script_names_the_bundle_as_vendor_expects():
    script = (REPO / "scripts" / "build_plotly.sh").read_text()
    dest = re.search(r"^dest=\$out/(\S+)$", script, re.M).group(1)
    assert dest.replace("$version", "9.8.7") == slim_name("9.8.7")


def test_build_scripts_banner_is_read_by_vendor(tmp_path):
    from camsensor.vendor import bundle_version

    script = (REPO / "scripts" / "build_plotly.sh").read_text()
    esbuild = re.search(r"^ESBUILD_VERSION=(\S+)$", script, re.M).group(1)
    banner = re.search(r'--banner:js="(.*?)"', script, re.S).group(1)
    bundle = tmp_path / "plotly.js"
    bundle.write_text(banner.replace("$version", "9.8.7").replace("$ESBUILD_VERSION", esbuild) + "\nvar Plotly=(()=>{})();\n")
    assert bundle.read_text().startswith("//# allFunctionsCalledOnLoad\n")   # V8's compile hint must be the first line
    assert bundle_version(bundle) == "9.8.7"
