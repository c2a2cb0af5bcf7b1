"""A real Dask cluster on loopback for bench/bench_dask.py and the tests (tests/dask): one `dask scheduler`
and N `dask worker` processes (each a nanny and its worker process, one thread), started with
the `dask` command exactly as a user would, and stopped by their own pids."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

BACKEND = Path(__file__).resolve().parents[1] / "backend"
START_DEADLINE_S = 120   # a deadline on a shared 2-core machine, not a timing assertion


def dask_command() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [shutil.which("dask") or "dask"]


class LocalDaskCluster:
    def __init__(self, workdir: Path, n_workers: int = 2, env: dict[str, str] | None = None,
                 preload: Path | None = None, tls_dir: Path | None = None):
        """tls_dir: certificates from scripts/dask_tls.sh; the cluster then speaks TLS only and admits
        only members with a certificate of that CA."""
        self.tls_dir = Path(tls_dir) if tls_dir else None
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.scheduler_file = self.workdir / "scheduler.json"
        self.n_workers, self.preload = n_workers, preload
        # the workers import this checkout's camsensor, as a deployment's would import the installed one
        self.env = {**os.environ, "PYTHONPATH": str(BACKEND),
                    **(env or {})}
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.address = ""

    def _spawn(self, args: list[str], log_name: str) -> subprocess.Popen:
        log = open(self.workdir / log_name, "ab")
        return subprocess.Popen(dask_command() + args, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                cwd=self.workdir, start_new_session=True)

    def _tls(self, role: str) -> list[str]:
        if self.tls_dir is None:
            return []
        return ["--tls-ca-file", str(self.tls_dir / "ca.pem"), "--tls-cert", str(self.tls_dir / f"{role}.pem"),
                "--tls-key", str(self.tls_dir / f"{role}-key.pem")]

    def security(self, role: str = "camsensor"):
        """distributed.Security of a member with `role`'s certificate (None without TLS)."""
        if self.tls_dir is None:
            return None
        from distributed import Security

        return Security(tls_ca_file=str(self.tls_dir / "ca.pem"), tls_client_cert=str(self.tls_dir / f"{role}.pem"),
                        tls_client_key=str(self.tls_dir / f"{role}-key.pem"), require_encryption=True)

    def start(self) -> LocalDaskCluster:
        host = "tls://127.0.0.1" if self.tls_dir else "127.0.0.1"
        self.scheduler = self._spawn(["scheduler", "--host", host, "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(self.scheduler_file), *self._tls("scheduler")],
                                     "scheduler.log")
        deadline = time.monotonic() + START_DEADLINE_S
        while not self.scheduler_file.exists():
            if self.scheduler.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"dask scheduler did not start: see {self.workdir / 'scheduler.log'}")
            time.sleep(0.1)
        self.address = json.loads(self.scheduler_file.read_text())["address"]
        for _ in range(self.n_workers):
            self.add_worker()
        self.wait_for_workers(self.n_workers)
        return self

    def add_worker(self) -> subprocess.Popen:
        args = ["worker", "--scheduler-file", str(self.scheduler_file), "--host", "127.0.0.1", "--nworkers", "1",
                "--nthreads", "1", "--no-dashboard", "--local-directory", str(self.workdir / "workers"),
                *self._tls("worker")]
        if self.preload:
            args += ["--preload", str(self.preload)]
        proc = self._spawn(args, f"worker{len(self.workers)}.log")
        self.workers.append(proc)
        return proc

    def client(self):
        from distributed import Client

        return Client(self.address, timeout=30, set_as_default=False, security=self.security())

    def wait_for_workers(self, n: int) -> None:
        with self.client() as client:
            client.wait_for_workers(n, timeout=START_DEADLINE_S)

    def stop(self) -> None:
        for proc in self.workers + ([self.scheduler] if self.scheduler else []):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)   # its own session: the nanny and its worker process
        for proc in self.workers + ([self.scheduler] if self.scheduler else []):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def __enter__(self) -> LocalDaskCluster:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc) -> None:
        self.stop()
