#!/usr/bin/env bash
# Set up, then run every test. Browser tests need Debian's chromium at /usr/bin/chromium:
# installed here when missing and we are root; otherwise they are skipped (CI requires them).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
# Debian packages the tests drive: chromium (browser tests), python3-mrcal (the mrcal export's reader),
# mrcal (mrcal-triangulate, the reader of the mrcal export's command line), patch (the VINS patch)
MISSING=()
[[ -x /usr/bin/chromium ]] || MISSING+=(chromium)
/usr/bin/python3 -c "import mrcal" 2>/dev/null || MISSING+=(python3-mrcal)
command -v mrcal-triangulate >/dev/null || MISSING+=(mrcal)
command -v patch >/dev/null || MISSING+=(patch)
if (( ${#MISSING[@]} )); then
  if [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
    echo "test: installing ${MISSING[*]} with apt-get ..." >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${MISSING[@]}" >/dev/null
  else
    echo "note: ${MISSING[*]} missing; the tests that need them are skipped (apt-get install ${MISSING[*]})" >&2
  fi
fi
# Lint first (a second): what and where is [tool.ruff] in pyproject.toml
.venv/bin/ruff check --quiet || { echo "test: ruff found the problems above (.venv/bin/ruff check --fix fixes the safe ones)" >&2; exit 1; }
# Types: the core, strictly ([tool.mypy] in pyproject.toml). About 30 s from cold, so it runs beside
# the tests and its verdict comes after theirs.
MYPY_LOG=$(mktemp)
trap 'rm -f "$MYPY_LOG"' EXIT
.venv/bin/mypy >"$MYPY_LOG" 2>&1 &
MYPY_PID=$!
# Two test processes by default (pytest-xdist, an idle process takes tests queued for the other):
# CI on 2 cores takes about 15 minutes instead of 20-22.
# CAMSENSOR_TEST_WORKERS=0 runs them in this process; a -n of your own wins.
WORKERS=${CAMSENSOR_TEST_WORKERS:-2}
XDIST=()
[[ $WORKERS != 0 ]] && XDIST=(-n "$WORKERS" --dist worksteal)
STATUS=0
.venv/bin/python -m pytest "${XDIST[@]}" "$@" || STATUS=$?
if ! wait "$MYPY_PID"; then
  cat "$MYPY_LOG" >&2
  echo "test: mypy found the type errors above in backend/camsensor/core" >&2
  exit 1
fi
exit "$STATUS"
