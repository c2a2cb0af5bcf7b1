"""Throughput of the Dask executor: 8 concurrent analyses of 100 rendered VGA images each,
on a loopback Dask cluster of 1 and of 2 workers (and the local pool for reference).

    PYTHONPATH=backend python bench/bench_dask.py [--images 100] [--analyses 8] [--data shared|send]

Each analysis belongs to its own project holding the same 100 images (core.synthetic's demo
sessions, 640x480 PNG), so each one detects its own 800 ... corners: detection chunks and the
pipeline are all Dask tasks. Uploads are not timed; the clock runs from the 8 POSTs to the
last analysis' end, through the real app (TestClient), with the web process as the single
SQLite writer. Workers: `dask worker --nworkers 1 --nthreads 1` each, warmed (imports done)
before timing. Every run's intrinsics are checked to equal the first run's (to 1e-9).
The load average is printed around each run: on a shared machine it says what else ran.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from cluster import LocalDaskCluster  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from machine import cpu_model  # noqa: E402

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


def timed_run(settings: Settings, sessions, truth, n_analyses: int, cluster=None) -> tuple[float, list[dict], dict]:
    """Wall time of the analyses, their cameras, and the CPU seconds each part spent meanwhile."""
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
        projects = load_projects(client, sessions, truth, n_analyses)
        dask = cluster.client() if cluster else None
        before = {"server": cpu_s(), "scheduler": cpu_s(cluster.scheduler.pid) if cluster else 0.0,
                  "workers": sum(dask.run(_worker_cpu_s).values()) if dask else 0.0}
        started = time.perf_counter()
        jobs = [client.post(f"/api/projects/{p}/analyses", json={"model": "opencv5"}).json()["id"] for p in projects]
        while True:
            states = [client.get(f"/api/analyses/{j}").json() for j in jobs]
            if all(s["state"] in TERMINAL for s in states):
                break
            time.sleep(0.5)   # light polling: the server CPU printed is the jobs', not the poll's
        elapsed = time.perf_counter() - started
        after = {"server": cpu_s(), "scheduler": cpu_s(cluster.scheduler.pid) if cluster else 0.0,
                 "workers": sum(dask.run(_worker_cpu_s).values()) if dask else 0.0}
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
    ap.add_argument("--no-local", action="store_true", help="skip the local-pool reference run")
    args = ap.parse_args()

    print(f"machine: {cpu_model()}, {os.cpu_count()} cores visible, {len(os.sched_getaffinity(0))} usable")
    print(f"workload: {args.analyses} concurrent analyses x {args.images} rendered VGA images "
          f"(model opencv5), images to workers: {args.data}")
    t = time.perf_counter()
    sessions, truth = render(args.images)
    print(f"rendered {sum(len(s['images']) for s in sessions)} images in {time.perf_counter() - t:.1f} s")

    rows, reference = [], None
    configs = [] if args.no_local else [("local pool, 2 processes", 2, None)]
    configs += [("dask, 1 worker", None, 1), ("dask, 2 workers", None, 2)]
    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp:
        for label, local_workers, n_workers in configs:
            data_dir = Path(tmp) / label.replace(" ", "_").replace(",", "")
            load_before = os.getloadavg()
            if n_workers is None:
                settings = Settings(data_dir=data_dir, demo=False, detect_on_upload=False, workers=local_workers)
                elapsed, cameras, cpu = timed_run(settings, sessions, truth, args.analyses)
            else:
                with LocalDaskCluster(Path(tmp) / f"cluster{n_workers}", n_workers=n_workers) as cluster:
                    from camsensor.service.jobs.channel import preload_task

                    with cluster.client() as client:
                        client.run(preload_task, None)   # imports done before the clock starts, as on a running cluster
                    settings = Settings(data_dir=data_dir, demo=False, detect_on_upload=False,
                                        dask_scheduler=cluster.address, dask_data=args.data)
                    elapsed, cameras, cpu = timed_run(settings, sessions, truth, args.analyses, cluster)
            load_after = os.getloadavg()
            for camera in cameras:
                if reference is None:
                    reference = camera_numbers(camera)
                np.testing.assert_allclose(camera_numbers(camera), reference, rtol=0, atol=1e-9)
            rows.append((label, n_workers, elapsed, load_before, load_after))
            print(f"{label:<26} {elapsed:7.2f} s  {args.analyses / elapsed * 60:6.1f} analyses/min  "
                  f"{args.analyses * args.images / elapsed:6.1f} images/s   load avg before {load_before[0]:.2f}, "
                  f"after {load_after[0]:.2f} (1 min)")
            print(f"{'':<26} CPU s: server {cpu['server']:.1f}" + (
                f", scheduler {cpu['scheduler']:.1f}, workers {cpu['workers']:.1f}" if n_workers else
                " (local: the pool's processes are not counted)"))
    one = next(r for r in rows if r[1] == 1)
    two = next(r for r in rows if r[1] == 2)
    print(f"\nthroughput ratio, 2 workers / 1 worker: {one[2] / two[2]:.2f}x "
          f"(ideal 2.00x on 2 idle cores; this machine's cores are shared: see the load averages)")
    print("every analysis' intrinsics equal the first run's to 1e-9")


if __name__ == "__main__":
    main()
