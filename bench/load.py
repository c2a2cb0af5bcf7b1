"""A bounded load test of the web service: N concurrent clients against a local server.

Each client creates a project and a session, uploads M rendered VGA images (in requests of
--batch files), starts an analysis and polls it to the end. Afterwards every session is
checked through the API: the image count, the names, the sha256 of every image as listed
and of every file as served, against what was uploaded. Printed: lost and duplicated
images, server errors (5xx) and transport errors, analysis states, and p50/p95 latency
per request type.

The server is started here, on 127.0.0.1 (loopback only) with a temporary data dir, and
stopped at the end, whatever happens; every request has a timeout and the whole run a
deadline, so the script always ends by itself.

    python bench/load.py                        # 20 clients x 40 images
    python bench/load.py --clients 4 --images 10 --json
Exit code 0 when nothing was lost or duplicated, no 5xx, and every analysis succeeded.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import httpx

HOST = "127.0.0.1"
TERMINAL = ("succeeded", "failed", "interrupted", "cancelled")
BOARD = {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 20}


def render_images(n: int, seed: int = 0) -> list[tuple[str, bytes]]:
    """`n` distinct VGA PNGs of the demo board at 60-150 cm (camsensor.core.synthetic)."""
    import numpy as np

    from camsensor.core.synthetic import demo_sessions

    sessions, _truth = demo_sessions(np.random.default_rng(seed), n_per_session=-(-n // 3))
    images = [img for s in sessions for img in s["images"]]
    return images[:n]


class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.latency_s = defaultdict(list)
        self.status = defaultdict(int)
        self.transport_errors = []

    def call(self, client: httpx.Client, kind: str, method: str, url: str, **kwargs) -> httpx.Response | None:
        started = time.perf_counter()
        try:
            r = client.request(method, url, **kwargs)
        except httpx.HTTPError as exc:
            with self.lock:
                self.transport_errors.append(f"{kind}: {type(exc).__name__}: {exc}")
            return None
        elapsed = time.perf_counter() - started
        with self.lock:
            self.latency_s[kind].append(elapsed)
            self.status[r.status_code] += 1
        return r


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def start_server(data_dir: Path, port: int, log_path: Path, workers: int | None) -> subprocess.Popen:
    env = {**os.environ, "CAMSENSOR_LOG_LEVEL": "warning"}
    if workers:
        env["CAMSENSOR_WORKERS"] = str(workers)
    log = open(log_path, "ab")
    return subprocess.Popen([sys.executable, "-m", "camsensor.cli", "serve", "--host", HOST, "--port", str(port),
                             "--data-dir", str(data_dir), "--no-demo"],
                            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def wait_healthy(url: str, proc: subprocess.Popen, deadline: float) -> None:
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with {proc.returncode}")
        try:
            if httpx.get(url + "/api/health", timeout=5).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError("the server did not become healthy in time")


def stop_server(proc: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL the whole process group (the server and its workers)."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def run_client(k: int, url: str, images: list[tuple[str, bytes]], batch: int, stats: Stats, deadline: float,
               timeout_s: float, out: dict) -> None:
    record = out[k] = {"session_id": None, "analysis": None, "error": None}
    with httpx.Client(base_url=url, timeout=timeout_s) as client:
        r = stats.call(client, "create project", "POST", "/api/projects", json={"name": f"load client {k}"})
        if r is None or r.status_code != 201:
            record["error"] = "create project failed"
            return
        pid = r.json()["id"]
        r = stats.call(client, "create session", "POST", f"/api/projects/{pid}/sessions",
                       json={"label": "60-150cm", "range_cm": [60, 150], "board": BOARD})
        if r is None or r.status_code != 201:
            record["error"] = "create session failed"
            return
        sid = record["session_id"] = r.json()["id"]
        for start in range(0, len(images), batch):
            if time.monotonic() > deadline:
                record["error"] = "deadline during upload"
                return
            chunk = images[start:start + batch]
            r = stats.call(client, "upload", "POST", f"/api/sessions/{sid}/images",
                           files=[("files", (name, data, "image/png")) for name, data in chunk])
            if r is None or r.status_code != 200:
                record["error"] = f"upload failed ({None if r is None else r.status_code})"
                return
        r = stats.call(client, "start analysis", "POST", f"/api/projects/{pid}/analyses", json={"model": "paper"})
        if r is None or r.status_code != 202:
            record["error"] = f"start analysis failed ({None if r is None else r.text[:200]})"
            return
        aid = r.json()["id"]
        while time.monotonic() < deadline:
            r = stats.call(client, "poll analysis", "GET", f"/api/analyses/{aid}")
            if r is not None and r.status_code == 200 and r.json()["state"] in TERMINAL:
                record["analysis"] = r.json()
                return
            time.sleep(0.5)
        record["error"] = "deadline while polling the analysis"


def verify(url: str, images: list[tuple[str, bytes]], out: dict, stats: Stats, timeout_s: float) -> dict:
    """Lost and duplicated images per session, by name and by content (listed and served)."""
    expected = {name: hashlib.sha256(data).hexdigest() for name, data in images}
    lost = duplicated = corrupted = 0
    with httpx.Client(base_url=url, timeout=timeout_s) as client:
        for record in out.values():
            if record["session_id"] is None:
                lost += len(images)
                continue
            r = stats.call(client, "list images", "GET", f"/api/sessions/{record['session_id']}/images")
            listed = r.json() if r is not None and r.status_code == 200 else []
            names = [img["name"] for img in listed]
            lost += len(set(expected) - set(names))
            duplicated += len(names) - len(set(names)) + len(set(names) - set(expected))
            for img in listed:
                served = stats.call(client, "download image", "GET", img["file_url"])
                digest = hashlib.sha256(served.content).hexdigest() if served is not None else None
                if img["sha256"] != expected.get(img["name"]) or digest != img["sha256"]:
                    corrupted += 1
    return {"lost": lost, "duplicated": duplicated, "corrupted": corrupted}


def percentile(values: list[float], q: float) -> float:
    if len(values) == 1:
        return values[0]
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--images", type=int, default=40, help="images per client")
    parser.add_argument("--batch", type=int, default=5, help="images per upload request")
    parser.add_argument("--workers", type=int, default=None, help="server worker processes (default: its own)")
    parser.add_argument("--deadline", type=float, default=1200.0, help="seconds for the whole run")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per request")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    args = parser.parse_args(argv)

    started = time.monotonic()
    deadline = started + args.deadline
    images = render_images(args.images)
    with tempfile.TemporaryDirectory(prefix="camsensor-load-") as tmp:
        port = free_port()
        url = f"http://{HOST}:{port}"
        proc = start_server(Path(tmp) / "data", port, Path(tmp) / "server.log", args.workers)
        try:
            wait_healthy(url, proc, min(deadline, time.monotonic() + 120))
            stats, out = Stats(), {}
            threads = [threading.Thread(target=run_client, daemon=True, name=f"client-{k}",
                                        args=(k, url, images, args.batch, stats, deadline, args.timeout, out))
                       for k in range(args.clients)]
            load_started = time.monotonic()
            for t in threads:
                t.start()
            for t in threads:
                t.join(max(0.0, deadline - time.monotonic()) + 1)
            load_s = time.monotonic() - load_started
            checks = verify(url, images, out, stats, args.timeout)
            server_alive = proc.poll() is None
            log_tail = (Path(tmp) / "server.log").read_text(errors="replace")[-2000:]
        finally:
            stop_server(proc)

    states = defaultdict(int)
    for record in out.values():
        states[record["analysis"]["state"] if record["analysis"] else "not finished"] += 1
    summary = {
        "clients": args.clients, "images_per_client": args.images, "batch": args.batch,
        "uploaded": args.clients * args.images, **checks,
        "server_errors_5xx": sum(n for code, n in stats.status.items() if code >= 500),
        "transport_errors": len(stats.transport_errors), "status_codes": dict(sorted(stats.status.items())),
        "analyses": dict(states), "client_errors": [r["error"] for r in out.values() if r["error"]],
        "server_alive": server_alive, "load_seconds": round(load_s, 1),
        "total_seconds": round(time.monotonic() - started, 1),
        "latency_ms": {kind: {"n": len(v), "p50": round(percentile(v, 50) * 1000, 1),
                              "p95": round(percentile(v, 95) * 1000, 1)}
                       for kind, v in stats.latency_s.items()},
    }
    ok = (checks["lost"] == checks["duplicated"] == checks["corrupted"] == 0 and summary["server_errors_5xx"] == 0
          and summary["transport_errors"] == 0 and states.get("succeeded", 0) == args.clients and server_alive)
    summary["ok"] = ok
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.clients} clients x {args.images} images ({summary['uploaded']} uploads, {args.batch} per "
              f"request) in {summary['load_seconds']} s")
        print(f"lost {checks['lost']}, duplicated {checks['duplicated']}, corrupted {checks['corrupted']}, "
              f"5xx {summary['server_errors_5xx']}, transport errors {summary['transport_errors']}, "
              f"analyses {dict(states)}")
        print(f"{'request':<16}{'n':>6}{'p50 ms':>10}{'p95 ms':>10}")
        for kind, v in summary["latency_ms"].items():
            print(f"{kind:<16}{v['n']:>6}{v['p50']:>10.1f}{v['p95']:>10.1f}")
        for err in summary["client_errors"][:5] + stats.transport_errors[:5]:
            print("error:", err)
        print("OK" if ok else "NOT OK")
    if not ok and not server_alive:
        print(log_tail, file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
