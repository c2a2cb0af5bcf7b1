"""bench/load.py in its small mode: concurrent clients lose nothing, duplicate nothing, get no 5xx."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

LOAD = Path(__file__).resolve().parents[2] / "bench" / "load.py"


@pytest.mark.slow
def test_small_load_run_loses_nothing():
    proc = subprocess.run([sys.executable, str(LOAD), "--clients", "4", "--images", "10", "--batch", "3",
                           "--workers", "1", "--deadline", "400", "--json"],
                          capture_output=True, text=True, timeout=600)
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (summary["lost"], summary["duplicated"], summary["corrupted"]) == (0, 0, 0), summary
    assert (summary["server_errors_5xx"], summary["transport_errors"]) == (0, 0), summary
    assert summary["analyses"] == {"succeeded": 4}, summary
    assert summary["server_alive"] and summary["ok"] and proc.returncode == 0
    assert summary["latency_ms"]["upload"]["n"] == 4 * 4   # 10 images in requests of 3: 4 uploads per client
