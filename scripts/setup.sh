#!/usr/bin/env bash
# Create ./.venv (once) and install camsensor into it: `setup.sh` for the app, `setup.sh dev`
# for the test tools too. Nothing is reinstalled while pyproject.toml is unchanged, so a
# second start takes a second, not a minute.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
EXTRAS=${1:-}
TARGET=.
[[ -n $EXTRAS ]] && TARGET=".[$EXTRAS]"
STAMP=.venv/.camsensor-installed${EXTRAS:+-$EXTRAS}
WANT="$(cat pyproject.toml | sha256sum | cut -d' ' -f1) $("$PYTHON" -c 'import sys; print(sys.version.split()[0])')"

# Best effort: the dashboard's own plotly.js bundle, built once with npm from the source of the
# plotly.js version the plotly wheel ships. It holds the only traces the dashboard draws
# (scatter, bar, heatmap: 1.2 MB), which the browser starts far sooner than the official
# cartesian bundle (bench/bench_page.py prints when plotly.js is ready); without it the server serves the wheel's full bundle (4.8 MB; backend/camsensor/vendor.py).
# Its first line asks the browser to compile every function while the file downloads
# (V8's compile hint), not one by one on the page's main thread as each is first called.
ESBUILD_VERSION=0.28.2
build_plotly() {
  local version dest tmp
  version=$(.venv/bin/python -c 'from camsensor.vendor import bundle_version, wheel_bundle; print(bundle_version(wheel_bundle()) or "")' 2>/dev/null) || return 0
  [[ -n $version ]] || return 0
  dest=frontend/vendor/$(.venv/bin/python -c "from camsensor.vendor import slim_name; print(slim_name('$version'))")
  [[ -f $dest ]] && return 0
  if ! command -v npm >/dev/null 2>&1; then
    echo "setup: no npm here, so the dashboard serves the plotly wheel's full plotly.js (4.8 MB; its 1.2 MB bundle needs npm once)" >&2
    return 0
  fi
  echo "setup: building the dashboard's plotly.js $version bundle with npm (once, about 20 s) ..." >&2
  tmp=$(mktemp -d)
  cat > "$tmp/entry.js" <<'JS'
var Plotly = require("plotly.js/lib/core");   // scatter is part of the core
Plotly.register([require("plotly.js/lib/bar"), require("plotly.js/lib/heatmap")]);
module.exports = Plotly;
JS
  if (cd "$tmp" && npm init -y >/dev/null \
        && timeout 300 npm install --silent --no-audit --no-fund --ignore-scripts --fetch-retries=1 \
             "plotly.js@$version" "esbuild@$ESBUILD_VERSION" >/dev/null 2>&1 \
        && timeout 120 node_modules/.bin/esbuild entry.js --bundle --minify --format=iife --global-name=Plotly \
             --target=es2016 --define:global=window --define:define.amd=false --log-level=error --legal-comments=eof \
             --banner:js="//# allFunctionsCalledOnLoad
/** plotly.js (camsensor: scatter, bar, heatmap - minified) v$version; built from the plotly.js package with esbuild $ESBUILD_VERSION by scripts/setup.sh */" \
             --outfile=plotly.js) \
     && grep -q "v$version" <(head -c 400 "$tmp/plotly.js"); then
    mkdir -p frontend/vendor
    cp "$tmp/node_modules/plotly.js/LICENSE" frontend/vendor/LICENSE.plotly.js.txt
    mv "$tmp/plotly.js" "$dest"
    echo "setup: built $dest ($(( $(stat -c %s "$dest") / 1000 )) kB)" >&2
  else
    echo "setup: could not build plotly.js $version's bundle with npm (offline?), so the dashboard serves the plotly wheel's full plotly.js (4.8 MB)" >&2
  fi
  rm -rf "$tmp"
}

# the app's install is part of every extras' install, so any stamp of this pyproject will do for it
CANDIDATES=("$STAMP")
[[ -z $EXTRAS ]] && CANDIDATES=(.venv/.camsensor-installed*)
for stamp in "${CANDIDATES[@]}"; do
  if [[ -f $stamp && "$(cat "$stamp")" == "$WANT" ]] && .venv/bin/python -c "import camsensor" 2>/dev/null; then
    build_plotly
    exit 0
  fi
done
if [[ ! -x .venv/bin/python ]]; then
  echo "setup: creating .venv with $("$PYTHON" --version)" >&2
  "$PYTHON" -m venv .venv
fi
echo "setup: installing camsensor${EXTRAS:+ with its $EXTRAS tools} into .venv (first run: about a minute) ..." >&2
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e "$TARGET"
echo "$WANT" > "$STAMP"
build_plotly
echo "setup: done" >&2
