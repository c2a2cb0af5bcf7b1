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

# Best effort: the dashboard's own plotly.js bundle (scripts/build_plotly.sh), built once with
# npm for the plotly.js version the plotly wheel ships; without it the server serves the
# wheel's full bundle (4.8 MB).
build_plotly() {
  local version dest
  version=$(.venv/bin/python -c 'from camsensor.vendor import bundle_version, wheel_bundle; print(bundle_version(wheel_bundle()) or "")' 2>/dev/null) || return 0
  [[ -n $version ]] || return 0
  dest=frontend/vendor/$(.venv/bin/python -c "from camsensor.vendor import slim_name; print(slim_name('$version'))")
  [[ -f $dest ]] && return 0
  if ! command -v npm >/dev/null 2>&1; then
    echo "setup: no npm here, so the dashboard serves the plotly wheel's full plotly.js (4.8 MB; its 1.2 MB bundle needs npm once)" >&2
    return 0
  fi
  echo "setup: building the dashboard's plotly.js $version bundle with npm (once, 20-30 s) ..." >&2
  if bash scripts/build_plotly.sh "$version" frontend/vendor 2>/dev/null; then
    echo "setup: built $dest ($(( $(stat -c %s "$dest") / 1000 )) kB)" >&2
  else
    echo "setup: could not build plotly.js $version's bundle with npm (offline?), so the dashboard serves the plotly wheel's full plotly.js (4.8 MB)" >&2
  fi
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
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-compile --upgrade pip
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-compile -e "$TARGET"
# byte-compile what pip installed on every core at once (pip compiles file by file: 35 s, this 20 s on 2 cores)
.venv/bin/python -m compileall -q -j 0 .venv/lib >/dev/null 2>&1 || true
echo "$WANT" > "$STAMP"
build_plotly
echo "setup: done" >&2
