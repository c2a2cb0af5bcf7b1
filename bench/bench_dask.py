"""Throughput of the Dask executor: 8 concurrent analyses of 100 rendered VGA images each,
on a loopback Dask cluster of 1 and of 2 workers, against the local pool of 2 processes.

    PYTHONPATH=backend python bench/bench_dask.py [--images 100] [--analyses 8] [--rounds 3]
                                                  [--data shared|send] [--no-local]

Each analysis belongs to its own project holding the same 100 images (core.synthetic's demo
sessions, 640x480 PNG), so each one detects its own 800 ... corners: detection chunks and the
pipeline are all Dask tasks (or the local pool's). Uploads are not timed; the clock runs from
the 8 POSTs to the last analysis' end, through the real app (TestClient), with the web process
as the single SQLite writer. Workers: `dask worker --nworkers 1 --nthreads 1` each.

Every side warm: all three configurations are started first, side by side (the app with its
local pool, and the two clusters), and each runs one untimed analysis, so that the local pool's
processes are started and the Dask workers have imported camsensor and run the pipeline once
before any clock starts. Then the timed batches interleave: every round runs every
configuration once in turn (the order rotating by one each round), so a burst of load on the
shared machine hits all alike; the median over --rounds rounds is printed, with each round's
time and the load average around it. Every run's intrinsics are checked to equal the first
run's (to 1e-9). CPU beside wall: per batch, the web process's, the scheduler's and the
workers' (the local pool's worker processes for the local side), and their sum.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from cluster import LocalDaskCluster  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from machine import cpu_model, reference_loop_s  # noqa: E402

from camsensor.api.app import create_app  # noqa: E402
from camsensor.settings import Settings  # noqa: E402

TERMINAL = ("succeeded", "failed", "interrupted", "cancelled")


def render(n_images: int):
    from camsensor.core.synthetic import demo_sessions

    per_session = -(-n_images // 3)
    sessions, truth = demo_sessions(np.random.default_rng(11), n_per_session=per_session)
    kept, left = [], n_images
    for s in sessions:
        take = min(left, len(s["images"]))
        kept.append({**s, "images": s["images"][:take]})
        left -= take
    return kept, truth


def load_projects(client, sessions, truth, n_projects: int) -> list[int]:
    ids = []
    for k in range(n_projects):
        project = client.post("/api/projects", json={"name": f"bench {k}"}).json()
        for s in sessions:
            session = client.post(f"/api/projects/{project['id']}/sessions",
                                  json={"label": s["label"], "range_cm": list(s["range_cm"]),
                                        "board": truth.board.to_dict()}).json()
            files = [("files", (name, data, "image/png")) for name, data in s["images"]]
            r = client.post(f"/api/sessions/{session['id']}/images", files=files)
            assert r.status_code == 200, r.text
        ids.append(project["id"])
    return ids


def cpu_s(pid: int | None = None) -> float:
    """User + system CPU seconds of a process (this one by default), its threads included."""
    import psutil

    t = psutil.Process(pid).cpu_times()
    return t.user + t.system


def _worker_cpu_s() -> float:
    return cpu_s()


CLUSTER_PIDS: set[int] = set()   # every Dask scheduler and worker this bench started


def pool_cpu_s() -> float:
    """User + system CPU seconds of this process's child processes outside the Dask clusters:
    the local pool's workers (psutil counts a live child's own time)."""
    import psutil

    total = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            if child.pid in CLUSTER_PIDS or any(p.pid in CLUSTER_PIDS for p in child.parents()):
                continue
            t = child.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:   # a pool worker replaced meanwhile
            pass
    return total


def timed_batch(client, projects: list[int], cluster=None) -> tuple[float, list[dict], dict]:
    """Wall time of one analysis per project, run at once, their cameras, and the CPU seconds each
    part spent meanwhile."""
    dask = cluster.client() if cluster else None
    before = {"server": cpu_s(), "scheduler": cpu_s(cluster.scheduler.pid) if cluster else 0.0,
              "workers": sum(dask.run(_worker_cpu_s).values()) if dask else pool_cpu_s()}
    started = time.perf_counter()
    jobs = [client.post(f"/api/projects/{p}/analyses", json={"model": "opencv5"}).json()["id"] for p in projects]
    while True:
        states = [client.get(f"/api/analyses/{j}").json() for j in jobs]
        if all(s["state"] in TERMINAL for s in states):
            break
        time.sleep(0.5)   # light polling: the server CPU printed is the jobs', not the poll's
    elapsed = time.perf_counter() - started
    after = {"server": cpu_s(), "scheduler": cpu_s(cluster.scheduler.pid) if cluster else 0.0,
             "workers": sum(dask.run(_worker_cpu_s).values()) if dask else pool_cpu_s()}
    if dask:
        dask.close()
    bad = [s for s in states if s["state"] != "succeeded"]
    if bad:
        raise SystemExit(f"an analysis did not succeed: {bad[0]['state']}: {bad[0]['message']}")
    cameras = [client.get(f"/api/analyses/{j}/result").json()["sensor_model"]["camera"] for j in jobs]
    return elapsed, cameras, {k: after[k] - before[k] for k in before}


def camera_numbers(camera: dict) -> np.ndarray:
    return np.array([camera[k] for k in sorted(camera) if isinstance(camera[k], (int, float))
                     and not isinstance(camera[k], bool)] + list(camera["std"].values()), dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--images", type=int, default=100)
    ap.add_argument("--analyses", type=int, default=8)
    ap.add_argument("--data", choices=("shared", "send"), default="shared")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved timed rounds; medians are printed")
    ap.add_argument("--no-local", action="store_true", help="skip the local pool")
    args = ap.parse_args()

    print(f"machine: {cpu_model()}, {os.cpu_count()} cores visible, {len(os.sched_getaffinity(0))} usable; "
          f"load average {os.getloadavg()[0]:.2f}, reference loop {reference_loop_s():.2f} s (machine.py: about "
          "0.4 s on a quiet host)")
    print(f"workload: {args.analyses} concurrent analyses x {args.images} rendered VGA images "
          f"(model opencv5), images to workers: {args.data}")
    t = time.perf_counter()
    sessions, truth = render(args.images)
    print(f"rendered {sum(len(s['images']) for s in sessions)} images in {time.perf_counter() - t:.1f} s")

    configs = [] if args.no_local else [("local pool, 2 processes", 2, None)]
    configs += [("dask, 1 worker", None, 1), ("dask, 2 workers", None, 2)]
    reference = None
    times: dict[str, list[float]] = {label: [] for label, _, _ in configs}
    cpus: dict[str, list[dict]] = {label: [] for label, _, _ in configs}

    def check(cameras):
        nonlocal reference
        for camera in cameras:
            if reference is None:
                reference = camera_numbers(camera)
            np.testing.assert_allclose(camera_numbers(camera), reference, rtol=0, atol=1e-9)

    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp, contextlib.ExitStack() as stack:
        sides = []
        for label, local_workers, n_workers in configs:
            data_dir = Path(tmp) / label.replace(" ", "_").replace(",", "")
            cluster = None
            if n_workers is None:
                settings = Settings(data_dir=data_dir, demo=False, detect_on_upload=False, workers=local_workers)
            else:
                cluster = stack.enter_context(LocalDaskCluster(Path(tmp) / f"cluster{n_workers}", n_workers=n_workers))
                CLUSTER_PIDS.update(p.pid for p in [cluster.scheduler, *cluster.workers])
                from camsensor.service.jobs.channel import preload_task

                with cluster.client() as dask:
                    dask.run(preload_task, None)   # imports done, as on a running cluster
                settings = Settings(data_dir=data_dir, demo=False, detect_on_upload=False,
                                    dask_scheduler=cluster.address, dask_data=args.data)
            client = stack.enter_context(TestClient(create_app(settings), base_url="http://127.0.0.1"))
            projects = load_projects(client, sessions, truth, args.analyses)
            t = time.perf_counter()
            _, cameras, _ = timed_batch(client, projects[:1], cluster)   # the warm-up: untimed
            check(cameras)
            print(f"{label:<26} started and warmed (one analysis, {time.perf_counter() - t:.1f} s, not counted)",
                  flush=True)
            sides.append((label, n_workers, client, projects, cluster))
        for r in range(args.rounds):
            order = sides[r % len(sides):] + sides[:r % len(sides)]
            cells = []
            for label, _n_workers, client, projects, cluster in order:
                load_before = os.getloadavg()[0]
                elapsed, cameras, cpu = timed_batch(client, projects, cluster)
                check(cameras)
                times[label].append(elapsed)
                cpus[label].append(cpu)
                cells.append(f"{label} {elapsed:.1f} s (load {load_before:.1f}-{os.getloadavg()[0]:.1f})")
            print(f"round {r + 1}: " + "; ".join(cells), flush=True)

    print(f"\nmedians over {args.rounds} interleaved rounds, every side warm:")
    med = {label: statistics.median(v) for label, v in times.items()}
    total_cpu: dict[str, float] = {}
    for label, _, _ in configs:
        cpu = {k: statistics.median(c[k] for c in cpus[label]) for k in cpus[label][0]}
        total_cpu[label] = sum(cpu.values())
        print(f"{label:<26} {med[label]:7.2f} s  {args.analyses / med[label] * 60:6.1f} analyses/min  "
              f"{args.analyses * args.images / med[label]:6.1f} images/s;  CPU s: server {cpu['server']:.1f}"
              + (f", pool processes {cpu['workers']:.1f}" if label.startswith("local") else
                 f", scheduler {cpu['scheduler']:.1f}, workers {cpu['workers']:.1f}")
              + f", all {total_cpu[label]:.1f}")
    one, two = med["dask, 1 worker"], med["dask, 2 workers"]
    print(f"\nthroughput ratio, 2 workers / 1 worker: {one / two:.2f}x "
          f"(ideal 2.00x on 2 idle cores; this machine's cores are shared: see the load averages)")
    if not args.no_local:
        local = med["local pool, 2 processes"]
        print(f"throughput ratio, local pool / 1 worker: {one / local:.2f}x; local pool / 2 workers: {two / local:.2f}x")
        print("CPU per batch, all parts: " + ", ".join(
            f"{label} {total_cpu[label] / total_cpu['local pool, 2 processes']:.2f}x the local pool's" for label in med
            if not label.startswith("local")))
    print(f"every analysis' intrinsics equal the first run's to 1e-9; load average at the end "
          f"{os.getloadavg()[0]:.2f}, reference loop {reference_loop_s():.2f} s")


if __name__ == "__main__":
    main()
