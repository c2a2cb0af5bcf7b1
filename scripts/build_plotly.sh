#!/usr/bin/env bash
# build_plotly.sh VERSION OUT_DIR: the dashboard's own plotly.js bundle, built with npm from the
# source of plotly.js VERSION (the version the plotly wheel ships), into
# OUT_DIR/plotly-slim-VERSION.min.js with plotly.js's license beside it.
#
# It holds the only traces the dashboard draws (scatter, bar, heatmap: 1.2 MB), which the
# browser starts far sooner than the official cartesian bundle (bench/bench_page.py prints when
# plotly.js is ready); without it the server serves the wheel's full bundle (4.8 MB;
# backend/camsensor/vendor.py). Its first line asks the browser to compile every function while
# the file downloads (V8's compile hint), not one by one on the page's main thread as each is
# first called. Used by scripts/setup.sh and the Dockerfile. Exit status 1 when it could not
# build (no npm, offline), with the reason on stderr.
set -euo pipefail
ESBUILD_VERSION=0.28.2
version=${1:?usage: build_plotly.sh VERSION OUT_DIR}
out=${2:?usage: build_plotly.sh VERSION OUT_DIR}
dest=$out/plotly-slim-$version.min.js
if ! command -v npm >/dev/null 2>&1; then
  echo "build_plotly: no npm here" >&2
  exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cat > "$tmp/entry.js" <<'JS'
var Plotly = require("plotly.js/lib/core");   // scatter is part of the core
Plotly.register([require("plotly.js/lib/bar"), require("plotly.js/lib/heatmap")]);
module.exports = Plotly;
JS
if ! (cd "$tmp" && npm init -y >/dev/null \
      && timeout 300 npm install --silent --no-audit --no-fund --ignore-scripts --fetch-retries=1 \
           "plotly.js@$version" "esbuild@$ESBUILD_VERSION" >/dev/null 2>&1); then
  echo "build_plotly: npm could not install plotly.js@$version and esbuild@$ESBUILD_VERSION (offline?)" >&2
  exit 1
fi
(cd "$tmp" && timeout 120 node_modules/.bin/esbuild entry.js --bundle --minify --format=iife --global-name=Plotly \
   --target=es2016 --define:global=window --define:define.amd=false --log-level=error --legal-comments=eof \
   --banner:js="//# allFunctionsCalledOnLoad
/** plotly.js (camsensor: scatter, bar, heatmap - minified) v$version; built from the plotly.js package with esbuild $ESBUILD_VERSION by scripts/setup.sh */" \
   --outfile=plotly.js)
if ! grep -q "v$version" <(head -c 400 "$tmp/plotly.js"); then
  echo "build_plotly: the bundle does not name plotly.js v$version in its banner" >&2
  exit 1
fi
mkdir -p "$out"
cp "$tmp/node_modules/plotly.js/LICENSE" "$out/LICENSE.plotly.js.txt"
mv "$tmp/plotly.js" "$dest"
echo "build_plotly: built $dest ($(( $(stat -c %s "$dest") / 1000 )) kB)" >&2
