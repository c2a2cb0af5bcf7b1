"""Stopping leaves nothing behind: no "leaked semaphore objects" warning from multiprocessing's
resource tracker when the server stops (Ctrl-C or SIGTERM) or the CLI finishes with a spawned
worker pool. The tracker prints that warning when a process ends without releasing semaphores it
registered (its pool's queues and locks); it writes to the same stderr after the process is gone.

Oracle: the resource tracker's own warning text, read after every process of the run has ended."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from realserver import RealServer, group_pids

DATA = Path(__file__).resolve().parents[1] / "data" / "opencv_left_right"
LEAK = "leaked semaphore"
DRAIN_DEADLINE_S = 60   # a deadline on a shared machine, not a timing assertion


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_server_stop_leaks_no_semaphores(tmp_path, sig, status):
    server = RealServer(tmp_path / "data", env={"CAMSENSOR_WORKERS": "2"}).start()
    try:
        pgid = server.proc.pid
        server.proc.send_signal(sig)
        # the exit status a shell gives a command stopped by that signal (128 + its number)
        assert server.proc.wait(timeout=60) == status, server.log()
        deadline = time.monotonic() + DRAIN_DEADLINE_S   # the tracker writes its report as it ends
        while group_pids(pgid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not group_pids(pgid), "processes left running after the server stopped"
        assert LEAK not in server.log(), server.log()
    finally:
        server.stop()


@pytest.mark.slow
def test_cli_with_a_spawned_pool_leaks_no_semaphores(tmp_path):
    # another thread running makes the CLI spawn its detection workers (a fork would not be safe),
    # as on macOS or when camsensor is called from a threaded program
    code = ("import sys, threading, time\n"
            "threading.Thread(target=time.sleep, args=(600,), daemon=True).start()\n"
            f"sys.argv = ['camsensor', 'analyze', '--board', 'chessboard:9x6:25', '--session', 'left={DATA}',\n"
            f"            '--workers', '2', '--out', {str(tmp_path / 'm.json')!r}, '--quiet']\n"
            "from camsensor.cli import run\n"
            "run()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "m.json").exists()
    assert LEAK not in proc.stderr, proc.stderr
