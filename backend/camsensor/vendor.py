"""Which plotly.js the dashboard and the offline report use.

The plotly Python wheel ships the full plotly.js bundle (4.8 MB: every trace type, WebGL and
maps included). The dashboard draws three trace types (scatter, bar, heatmap), so
scripts/build_plotly.sh (run by scripts/setup.sh and by the Dockerfile's build stage) builds,
best effort, with npm and esbuild, a bundle of just those from the
plotly.js package of the wheel's own version, so the two always share an API:
frontend/vendor/plotly-slim-<version>.min.js, 1.2 MB. The official cartesian bundle (1.5 MB,
with box, violin, contour, image and more) took the browser far longer to start, and that
start-up comes before the first plot. Where it is missing, the wheel's full bundle is used.

CAMSENSOR_PLOTLY_JS=/path/to/plotly.min.js forces a file (any plotly.js bundle; it must exist).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

ENV_VAR = "CAMSENSOR_PLOTLY_JS"
_VERSION_RE = re.compile(rb"plotly\.js(?: \(([a-z0-9:, -]+?)(?: - minified)?\))? v(\d+\.\d+\.\d+)")


@dataclass(frozen=True)
class PlotlyBundle:
    path: Path
    kind: str            # "slim", "full" or "forced"
    version: str | None  # plotly.js version from the file's banner, None if it has none

    def describe(self) -> str:
        size_mb = self.path.stat().st_size / 1e6
        return f"plotly.js {self.version or '(unknown version)'} {self.kind} bundle, {size_mb:.1f} MB, {self.path}"


def wheel_bundle() -> Path:
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def bundle_version(path: Path) -> str | None:
    """The plotly.js version in the bundle's banner comment ("plotly.js (cartesian - minified) v4.1.1", "plotly.js (camsensor: ... - minified) v4.1.1")."""
    with open(path, "rb") as f:
        m = _VERSION_RE.search(f.read(2000))
    return m.group(2).decode() if m else None


def slim_name(version: str) -> str:
    return f"plotly-slim-{version}.min.js"


def plotly_bundle(frontend_dir: Path | None = None, environ: dict[str, str] | None = None) -> PlotlyBundle:
    """The bundle to serve: CAMSENSOR_PLOTLY_JS, else build_plotly.sh's slim bundle of the wheel's plotly.js
    version in <frontend_dir>/vendor/, else the wheel's full bundle."""
    environ = os.environ if environ is None else environ
    forced = environ.get(ENV_VAR, "").strip()
    if forced:
        path = Path(forced).expanduser()
        if not path.is_file():
            raise ValueError(f"{ENV_VAR}={forced!r}: no such file")
        return PlotlyBundle(path, "forced", bundle_version(path))
    full = wheel_bundle()
    version = bundle_version(full)
    if frontend_dir is not None and version:
        small = Path(frontend_dir) / "vendor" / slim_name(version)
        if small.is_file() and bundle_version(small) == version:
            return PlotlyBundle(small, "slim", version)
    return PlotlyBundle(full, "full", version)
