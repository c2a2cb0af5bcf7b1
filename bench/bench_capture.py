"""Guided capture, three measurements (each prints its ratio against a baseline run side by side):

    python bench/bench_capture.py shots --seeds 20    # shots to the stop rule: guided vs random vs ROS bars
    python bench/bench_capture.py latency --frames 40 # frame-to-overlay (the API) vs bare detection, 640x480
    python bench/bench_capture.py clients --seconds 20 # /api/health p95 with 4 capture clients vs idle

shots: a simulated operator (bench/capture_operator.py) follows each policy until the capture plan's
stop rule holds (every band's sigma within +-10% and the held-out coverage in 0.93-0.97); the three
policies run interleaved per seed (same seed, the same corner noise model and the same stop rule,
evaluated by the same capture_guidance.plan). A guided shot is every pose the operator holds, kept
or refused by the page's keep rule; random and ROS keep every photo. Goal: the guided policy needs
at least 30% fewer shots than each other, with a sigma(range) error no larger.

latency: the same rendered 640x480 JPEG frames (demo camera, noisy corners), alternately through a
running server's POST /api/capture/frame (upload, worker detection, JSON back: what the page waits
for before drawing) and through bare detection (core.detection.detect_bytes in this process).
Goal: median ratio <= 1.5.

clients: a server on this machine; /api/health p95 with nobody else, then with 4 clients each
sending frames as fast as the server answers (the page sends at most 5 a second). Idle and loaded
phases alternate. Goal: loaded p95 < 3x idle p95.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as in the CLI and the workers, before numpy loads
import numpy as np  # noqa: E402


def bench_shots(seeds: int, max_shots: int) -> None:
    import capture_operator as co

    policies = ("guided", "random", "ros")
    rows = {p: [] for p in policies}
    print(f"{'seed':>4} " + " ".join(f"{p + ' shots':>12} {p + ' err':>10}" for p in policies))
    for seed in range(seeds):
        line = [f"{seed:>4}"]
        for p in policies:   # interleaved: every seed runs each policy in turn
            r = co.run_policy(p, seed, max_shots=max_shots)
            rows[p].append(r)
            line.append(f"{r['shots']:>11}{'' if r['stopped'] else '+'} {r['sigma_range_error']:>10.3f}")
        line.append(f"  (guided kept {rows['guided'][-1]['kept']})")
        print(" ".join(line), flush=True)
    print("(+: stopped at the cap before the stop rule held; err: RMS relative error of the fitted sigma(range) line "
          "over 0.6-1.5 m; guided shots count the poses the keep rule refused)")
    g = rows["guided"]
    for other in ("random", "ros"):
        o = rows[other]
        ratios = [a["shots"] / b["shots"] for a, b in zip(g, o)]
        print(f"guided / {other}: median shots {statistics.median(r['shots'] for r in g):.0f} vs "
              f"{statistics.median(r['shots'] for r in o):.0f}; mean shots {np.mean([r['shots'] for r in g]):.1f} vs "
              f"{np.mean([r['shots'] for r in o]):.1f}; ratio of mean shots {np.mean([r['shots'] for r in g]) / np.mean([r['shots'] for r in o]):.2f} "
              f"(median per-seed ratio {statistics.median(ratios):.2f}; goal <= 0.70); mean sigma(range) error "
              f"{np.mean([r['sigma_range_error'] for r in g]):.3f} vs {np.mean([r['sigma_range_error'] for r in o]):.3f} "
              f"(goal: no larger)")


def _frames(n: int) -> list[bytes]:
    import cv2

    from camsensor.core.synthetic import (DEMO_BOARD, DEMO_SIGMA, default_camera, noisy_corners, project_corners,
                                          random_poses, render_board_image)

    rng = np.random.default_rng(5)
    camera = default_camera("paper")
    out = []
    for T in random_poses(DEMO_BOARD, camera, (0.6, 1.5), n, rng):
        exact, _, pts = project_corners(camera, DEMO_BOARD, T)
        drawn = noisy_corners(exact, np.linalg.norm(pts, axis=1), DEMO_SIGMA, rng)
        img = render_board_image(camera, DEMO_BOARD, T, rng, corner_noise_px=drawn - exact, blur_px=0.5,
                                 image_noise_gray=1.5)
        out.append(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
    return out


class _Server:
    """`camsensor serve` in a subprocess (whole process, as a user runs it) on a free port."""

    def __init__(self, workers: int = 2):
        import socket
        import subprocess
        import tempfile
        import urllib.request

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.tmp = tempfile.TemporaryDirectory()
        env = {**os.environ, "CAMSENSOR_WORKERS": str(workers), "CAMSENSOR_LOG_LEVEL": "warning"}
        self.proc = subprocess.Popen([sys.executable, "-m", "camsensor", "serve", "--host", "127.0.0.1", "--port",
                                      str(self.port), "--data-dir", self.tmp.name + "/data", "--no-demo"], env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(self.url + "/api/health", timeout=2):
                    break
            except OSError:
                time.sleep(0.2)
        else:
            raise SystemExit("the server did not start")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(15)
        self.tmp.cleanup()


def _post_frame(conn, data: bytes, client: str, timing: dict | None = None) -> dict:
    import json

    conn.request("POST", f"/api/capture/frame?board=chessboard:9x6:20&client={client}", body=data,
                 headers={"Content-Type": "image/jpeg"})
    r = conn.getresponse()
    body = r.read()
    if timing is not None:   # Server-Timing: decode, detect, worker (the task), server (the endpoint), ms
        for part in (r.getheader("Server-Timing") or "").split(","):
            name, _, dur = part.strip().partition(";dur=")
            if dur:
                timing[name] = float(dur) / 1e3
    return json.loads(body) if r.status == 200 else {"status": r.status}


def _cpu_s(proc) -> float:
    """CPU seconds (user + system) of a process and its children alive now (the server and its workers)."""
    total = 0.0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except Exception:   # a worker replaced meanwhile
            pass
    return total


def bench_latency(n_frames: int) -> None:
    import http.client

    import cv2
    import psutil

    from camsensor.core.board import BoardSpec
    from camsensor.core.detection import detect_bytes

    cv2.setNumThreads(1)   # the detector's settings in a worker (pool.worker_init); OPENBLAS_NUM_THREADS=1 above
    frames = _frames(n_frames)
    board = BoardSpec.parse("chessboard:9x6:20")
    server = _Server()
    served = psutil.Process(server.proc.pid)
    try:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
        for data in frames[:3]:   # warm the worker and the connection
            _post_frame(conn, data, "warm")
            detect_bytes(data, board, method="classic")
        api_s, bare_s, client_cpu, bare_cpu, parts = [], [], [], [], []
        server_cpu0 = _cpu_s(served)   # the server and its workers do nothing else meanwhile
        for data in frames:   # interleaved, same frame on both sides
            timing = {}
            c, t = time.process_time(), time.perf_counter()
            det = _post_frame(conn, data, "bench", timing)
            api_s.append(time.perf_counter() - t)
            client_cpu.append(time.process_time() - c)
            parts.append(timing)
            assert det.get("found"), det
            c, t = time.process_time(), time.perf_counter()
            detect_bytes(data, board, method="classic")
            bare_s.append(time.perf_counter() - t)
            bare_cpu.append(time.process_time() - c)
        server_cpu = (_cpu_s(served) - server_cpu0) / len(frames)
    finally:
        server.stop()
    med = statistics.median
    api_cpu = med(client_cpu) + server_cpu
    ratios = [a / b for a, b in zip(api_s, bare_s)]
    print(f"{n_frames} frames 640x480 JPEG (the same frame on both sides, interleaved; detector 'classic', one "
          f"OpenCV and one OpenBLAS thread on both sides)")
    print(f"frame-to-overlay (POST /api/capture/frame until its JSON is read: upload, queue, worker decode + "
          f"detection + distance/sharpness/stillness, answer): median {med(api_s) * 1e3:.1f} ms wall, "
          f"{api_cpu * 1e3:.1f} ms CPU (the client's median + the server's and its workers' mean)")
    print(f"bare detection (core.detection.detect_bytes in this process: decode + detection): median "
          f"{med(bare_s) * 1e3:.1f} ms wall, {med(bare_cpu) * 1e3:.1f} ms CPU")
    keys = [k for k in ("decode", "detect", "worker", "server") if all(k in p for p in parts)]
    if keys:
        w = {k: med(p[k] for p in parts) * 1e3 for k in keys}
        print("where the frame's time goes (medians, Server-Timing): " + ", ".join(f"{k} {v:.1f} ms" for k, v in w.items())
              + (f"; the worker beyond decode + detection {w['worker'] - w['decode'] - w['detect']:.1f} ms"
                 if {"worker", "decode", "detect"} <= w.keys() else "")
              + (f"; queue + pipe {w['server'] - w['worker']:.1f} ms" if {"server", "worker"} <= w.keys() else "")
              + (f"; HTTP outside the endpoint {med(api_s) * 1e3 - w['server']:.1f} ms" if "server" in w else ""))
    print(f"ratio frame-to-overlay / bare detection: median per frame {med(ratios):.2f} wall (p90 "
          f"{np.percentile(ratios, 90):.2f}), {api_cpu / med(bare_cpu):.2f} CPU; goal <= 1.5")


def _health_p95(url_port: int, seconds: float) -> list[float]:
    import http.client

    conn = http.client.HTTPConnection("127.0.0.1", url_port, timeout=30)
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.perf_counter()
        conn.request("GET", "/api/health")
        conn.getresponse().read()
        out.append(time.perf_counter() - t)
        time.sleep(0.02)
    return out


def bench_clients(seconds: float, rounds: int) -> None:
    import http.client

    frames = _frames(8)
    server = _Server()
    try:
        idle, loaded, sent, busy = [], [], [0], [0]
        for _ in range(rounds):   # idle and loaded phases alternate
            idle += _health_p95(server.port, seconds / rounds)
            stop = threading.Event()

            def client(k: int, stop: threading.Event = stop):
                conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
                i = 0
                while not stop.is_set():
                    det = _post_frame(conn, frames[(i + k) % len(frames)], f"c{k}")
                    sent[0] += 1
                    busy[0] += det.get("status") == 503
                    i += 1

            threads = [threading.Thread(target=client, args=(k,)) for k in range(4)]
            for t in threads:
                t.start()
            loaded += _health_p95(server.port, seconds / rounds)
            stop.set()
            for t in threads:
                t.join()
    finally:
        server.stop()
    p_idle, p_loaded = np.percentile(idle, 95), np.percentile(loaded, 95)
    print(f"/api/health: idle p95 {p_idle * 1e3:.1f} ms ({len(idle)} requests); with 4 capture clients p95 "
          f"{p_loaded * 1e3:.1f} ms ({len(loaded)} requests; the clients sent {sent[0]} frames, {busy[0]} answered 503 busy)")
    print(f"ratio loaded / idle p95: {p_loaded / p_idle:.2f} (goal < 3)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("shots")
    s.add_argument("--seeds", type=int, default=20)
    s.add_argument("--max-shots", type=int, default=150)
    lat = sub.add_parser("latency")
    lat.add_argument("--frames", type=int, default=40)
    c = sub.add_parser("clients")
    c.add_argument("--seconds", type=float, default=20.0)
    c.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args()
    if args.what == "shots":
        bench_shots(args.seeds, args.max_shots)
    elif args.what == "latency":
        bench_latency(args.frames)
    else:
        bench_clients(args.seconds, args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
