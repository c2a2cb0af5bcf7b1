"""Analyses, detection and simulations on a real Dask cluster (tests/dask/conftest.py: a
`dask scheduler` and two `dask worker` processes on loopback), through the real app.

Oracle for every number: the same images analysed by the local executor (today's process
pool), whose detections and intrinsics the Dask results must equal to 1e-9. The fault tests
hold the analysis at a gate in the worker (gate_preload.py, loaded with `dask worker --preload`)
so they act while its task surely runs, never racing a fast pipeline; no assertion is timed,
every wait is a deadline."""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="the Dask executor tests need `distributed` "
                                          "(pip install 'camsensor[dask]'; CI installs it with .[dev])")

sys.path.insert(0, str(Path(__file__).parents[1] / "api"))
from api_helpers import project_with_demo_images, wait_for  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402

from camsensor.core.board import BoardSpec  # noqa: E402
from camsensor.api.app import create_app  # noqa: E402
from camsensor.settings import Settings  # noqa: E402
from camsensor.store import repo  # noqa: E402

DEADLINE_S = 120
OPTIONS = {"model": "opencv5"}


def app_client(data_dir: Path, **settings) -> TestClient:
    return TestClient(create_app(Settings(data_dir=data_dir, demo=False, detect_on_upload=False, **settings)),
                      base_url="http://127.0.0.1")


def deadline_wait(predicate, what: str, timeout: float = DEADLINE_S):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"{what}: not reached after {timeout} s")


def start_analysis(client, demo, name: str) -> int:
    project, _sessions, _ids = project_with_demo_images(client, demo, name)
    r = client.post(f"/api/projects/{project['id']}/analyses", json=OPTIONS)
    assert r.status_code == 202, r.text
    return r.json()["id"]


def outcome(client, analysis_id: int) -> dict:
    """The finished job: its row, its result, and its stored detections by image name."""
    status = wait_for(client, analysis_id)
    out = {"status": status, "result": None, "detections": {}}
    if status["state"] == "succeeded":
        out["result"] = client.get(f"/api/analyses/{analysis_id}/result").json()
    store = client.app.state.store
    with store.connect() as conn:
        inputs = repo.analysis_inputs(conn, analysis_id)
        cached = repo.cached_detections(conn, [img["image_id"] for img in inputs["images"]],
                                        repo.board_key(BoardSpec.from_dict(inputs["board"])))
    out["detections"] = {img["name"]: cached.get(img["image_id"]) for img in inputs["images"]}
    return out


def numbers(tree) -> list[float]:
    """Every number in a JSON tree, in a fixed order (the camera block: values, std, covariance)."""
    if isinstance(tree, bool) or tree is None or isinstance(tree, str):
        return []
    if isinstance(tree, (int, float)):
        return [float(tree)]
    if isinstance(tree, dict):
        return [x for k in sorted(tree) for x in numbers(tree[k])]
    return [x for v in tree for x in numbers(v)]


def assert_same_as_local(got: dict, oracle: dict) -> None:
    assert got["status"]["state"] == "succeeded", got["status"]["message"]
    assert set(got["detections"]) == set(oracle["detections"])
    for name, det in oracle["detections"].items():
        mine = got["detections"][name]
        assert mine["found"] == det["found"] and mine["ids"] == det["ids"], name
        np.testing.assert_allclose(mine["corners_px"], det["corners_px"], rtol=0, atol=1e-9, err_msg=name)
    cam, cam_local = got["result"]["sensor_model"]["camera"], oracle["result"]["sensor_model"]["camera"]
    assert cam["model"] == cam_local["model"] and len(numbers(cam)) > 10
    np.testing.assert_allclose(numbers(cam), numbers(cam_local), rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def local_oracle(tmp_path_factory, demo):
    """The local executor (one pool process) on the demo images: what every Dask run must equal."""
    with app_client(tmp_path_factory.mktemp("local") / "data", workers=1) as client:
        assert client.get("/api/health").json()["executor"] == {"kind": "local", "workers": 1, "scheduler": None,
                                                               "message": None}
        got = outcome(client, start_analysis(client, demo, "local"))
    assert got["status"]["state"] == "succeeded", got["status"]["message"]
    assert got["result"]["sensor_model"]["provenance"]["inputs"]["executor"] == {"kind": "local"}
    assert sum(1 for d in got["detections"].values() if d["found"]) == 12   # control: there is something to compare
    return got


def worker_pids(dask_client) -> dict[str, int]:
    return dask_client.run(os.getpid)   # worker address -> the pid of its worker process (not the nanny)


def processing(dask_client, prefix: str) -> dict[str, str]:
    """Worker address -> key of a task whose key starts with prefix, for the tasks running now."""
    return {addr: key for addr, keys in dask_client.processing().items() for key in keys if str(key).startswith(prefix)}


@pytest.fixture
def gate(gate_dir):
    """The worker-side gate (gate_preload.py): closed for the test, opened (and cleared) after."""
    for f in gate_dir.iterdir():
        f.unlink()
    yield gate_dir
    (gate_dir / "release").write_text("")


# ------------------------------------------------------------------------------------ results

def test_health_reports_the_dask_executor_and_its_workers_but_not_its_address(cluster, tmp_path):
    with app_client(tmp_path / "data", dask_scheduler=cluster.address, api_token="t0ken") as client:
        health = deadline_wait(lambda: (h := client.get("/api/health").json())["executor"]["workers"] == 2 and h,
                               "health reports both workers")
        assert client.get("/api/executor").status_code == 401   # the address is behind the token
        full = client.get("/api/executor", headers={"Authorization": "Bearer t0ken"}).json()
    assert health["status"] == "ok"
    assert health["executor"] == {"kind": "dask", "workers": 2, "scheduler": None, "message": None}
    assert cluster.address.split("://")[1] not in str(health)
    assert full == {"kind": "dask", "workers": 2, "scheduler": cluster.address, "message": None}


@pytest.mark.parametrize("data_mode, mount", [
    ("shared", None),          # the workers see the data dir at the server's path
    ("shared", "symlink"),     # ... at another path: CAMSENSOR_DASK_DATA_DIR maps it
    ("send", "nowhere"),       # the bytes travel with the tasks: no worker could read a file there
    ("auto", "nowhere"),       # a worker that cannot see the file gets its bytes
])
def test_an_analysis_on_dask_equals_the_local_executors(cluster, demo, local_oracle, tmp_path, data_mode, mount):
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    worker_dir = {None: None, "symlink": tmp_path / "mounted", "nowhere": tmp_path / "not-mounted"}[mount]
    if mount == "symlink":
        worker_dir.symlink_to(data_dir)
    with app_client(data_dir, dask_scheduler=cluster.address, dask_data=data_mode, dask_data_dir=worker_dir) as client:
        got = outcome(client, start_analysis(client, demo, "local"))   # the same name: the same provenance
    assert_same_as_local(got, local_oracle)
    assert got["status"]["detections"] == {"computed": 12, "cached": 0}
    executor = got["result"]["sensor_model"]["provenance"]["inputs"]["executor"]
    assert executor["kind"] == "dask" and executor["scheduler"] == cluster.address
    assert executor["worker"].startswith("tcp://127.0.0.1:")


def test_shared_images_at_a_wrong_mount_fail_with_what_to_do(cluster, demo, tmp_path):
    """The control for the `send` case above: with `shared`, nothing could be read at that mount."""
    with app_client(tmp_path / "data", dask_scheduler=cluster.address, dask_data="shared",
                    dask_data_dir=tmp_path / "not-mounted") as client:
        got = outcome(client, start_analysis(client, demo, "lab"))
    assert got["status"]["state"] == "failed"
    reasons = {d["reason"] for d in got["detections"].values()}
    assert len(got["detections"]) == 12 and all(
        r.startswith(f"the Dask worker cannot read {tmp_path / 'not-mounted'}/") and "CAMSENSOR_DASK_DATA_DIR" in r
        and "CAMSENSOR_DASK_DATA=send" in r for r in reasons), reasons


def test_detection_after_upload_runs_on_the_cluster_and_the_analysis_reuses_it(cluster, demo, local_oracle, tmp_path):
    settings = Settings(data_dir=tmp_path / "data", demo=False, detect_on_upload=True, dask_scheduler=cluster.address)
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
        project, _sessions, ids = project_with_demo_images(client, demo, "local")
        store = client.app.state.store
        key = repo.board_key(demo[1].board)
        with store.connect() as conn:
            deadline_wait(lambda: len(repo.detected_ids(conn, list(ids.values()), key)) == 12,
                          "the background detections are stored")
        r = client.post(f"/api/projects/{project['id']}/analyses", json=OPTIONS)
        got = outcome(client, r.json()["id"])
    assert got["status"]["detections"] == {"computed": 0, "cached": 12}
    assert_same_as_local(got, local_oracle)


# ------------------------------------------------------------------------------------ faults

def test_a_worker_killed_mid_analysis_is_rerun_and_the_analysis_succeeds(cluster, dask_client, demo, local_oracle,
                                                                         tmp_path, gate):
    with app_client(tmp_path / "data", dask_scheduler=cluster.address) as client:
        analysis_id = start_analysis(client, demo, "gated")
        running = deadline_wait(lambda: processing(dask_client, f"camsensor-analysis-{analysis_id}-"),
                                "the analysis task runs on a worker")
        (victim,) = running
        pid = worker_pids(dask_client)[victim]
        deadline_wait(lambda: (gate / f"started-{pid}").exists(), "the task is inside the pipeline")
        os.kill(pid, signal.SIGKILL)
        # the scheduler reruns it: on the other worker, or on the one the nanny restarts
        rerun = deadline_wait(lambda: [f for f in gate.glob("started-*") if f.name != f"started-{pid}"],
                              "the task started again after the kill")
        assert client.get(f"/api/analyses/{analysis_id}").json()["state"] == "running"
        (gate / "release").write_text("")
        got = outcome(client, analysis_id)
    assert_same_as_local(got, {**local_oracle})
    executor = got["result"]["sensor_model"]["provenance"]["inputs"]["executor"]
    assert executor["worker"] != victim and len(rerun) == 1
    cluster.wait_for_workers(2)   # the nanny brought the killed worker back, for the next tests


def test_cancel_reaches_the_running_task_on_its_worker(cluster, dask_client, demo, tmp_path, gate):
    with app_client(tmp_path / "data", dask_scheduler=cluster.address) as client:
        analysis_id = start_analysis(client, demo, "gated")
        deadline_wait(lambda: list(gate.glob("started-*")), "the task is inside the pipeline")
        r = client.post(f"/api/analyses/{analysis_id}/cancel")
        assert r.status_code == 200 and r.json()["state"] == "cancelled"
        # the worker stops at its next progress point (the gate reports progress): not after the gate opens
        deadline_wait(lambda: list(gate.glob("cancelled-*")), "the task on the worker stopped")
        assert wait_for(client, analysis_id)["state"] == "cancelled"
        assert client.get(f"/api/analyses/{analysis_id}/result").status_code == 409
        deadline_wait(lambda: not processing(dask_client, f"camsensor-analysis-{analysis_id}-"),
                      "the scheduler forgot the task")


def test_a_server_stopped_mid_analysis_leaves_it_interrupted(cluster, dask_client, demo, tmp_path, gate):
    data_dir = tmp_path / "data"
    with app_client(data_dir, dask_scheduler=cluster.address) as client:
        analysis_id = start_analysis(client, demo, "gated")
        deadline_wait(lambda: list(gate.glob("started-*")), "the task is inside the pipeline")
    deadline_wait(lambda: list(gate.glob("cancelled-*")), "the task on the worker stopped with the server")
    with app_client(data_dir, workers=1) as client:   # the next server, on the same data dir
        status = client.get(f"/api/analyses/{analysis_id}").json()
    assert status["state"] == "interrupted" and "stopped" in status["message"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_fails_jobs_with_the_reason_and_the_server_keeps_serving(demo, tmp_path):
    address = f"tcp://127.0.0.1:{free_port()}"   # nothing listens there
    with app_client(tmp_path / "data", dask_scheduler=address, dask_wait_s=1) as client:
        got = outcome(client, start_analysis(client, demo, "lab"))
        assert got["status"]["state"] == "failed"
        assert got["status"]["message"].startswith(
            f"cannot reach the Dask scheduler at {address}: is `dask scheduler` running? (CAMSENSOR_DASK_SCHEDULER)")
        assert client.get("/api/projects").status_code == 200
        health = client.get("/api/health")
        assert health.status_code == 200 and health.json()["status"] == "ok"
        executor = health.json()["executor"]
        assert (executor["kind"], executor["workers"], executor["scheduler"]) == ("dask", 0, None)
        assert executor["message"].startswith("cannot reach the Dask scheduler at (its address: GET /api/executor)")
        assert address not in health.text   # no address without the token (health needs none)
        full = client.get("/api/executor").json()   # this server has no token: every route is open
        assert full["scheduler"] == address and full["message"].startswith(f"cannot reach the Dask scheduler at {address}")


# ------------------------------------------------------------------------------------ simulations and the CLI

def test_a_simulation_on_dask_equals_the_local_executors(cluster, tmp_path):
    body = {"experiment": "paper-table2", "seeds": 1, "steps": 60, "particles": 5}
    results = {}
    for kind, extra in (("local", {"workers": 1}), ("dask", {"dask_scheduler": cluster.address})):
        with app_client(tmp_path / kind, **extra) as client:
            sim = client.post("/api/simulations", json=body).json()
            status = wait_for(client, sim["id"], "simulations")
            assert status["state"] == "succeeded", status
            results[kind] = client.get(f"/api/simulations/{sim['id']}/result").json()
    local, dask = (results[k]["settings"] for k in ("local", "dask"))
    assert list(local) == list(dask) == ["accurate", "under", "over"]
    np.testing.assert_allclose(numbers(dask), numbers(local), rtol=0, atol=1e-9)


def test_cli_analyze_with_dask_detects_on_the_cluster(cluster, demo, tmp_path, capsys, monkeypatch):
    import json

    from camsensor.cli.main import main

    sessions, truth = demo
    args = []
    for s in sessions:
        folder = tmp_path / "images" / s["label"]
        folder.mkdir(parents=True)
        for name, data in s["images"]:
            (folder / name).write_bytes(data)
        args += ["--session", f"{s['label']}={folder}"]
    common = ["analyze", *args, "--board", str(truth.board), "--model", "opencv5", "--quiet"]
    assert main([*common, "--workers", "1", "--result", str(tmp_path / "local.json")]) == 0
    for mode in ("auto", "send"):
        assert main([*common, "--dask", cluster.address, "--dask-data", mode,
                     "--result", str(tmp_path / f"{mode}.json")]) == 0
        local, dask = (json.loads((tmp_path / f).read_text()) for f in ("local.json", f"{mode}.json"))
        assert local["corners"] == dask["corners"]
        np.testing.assert_allclose(numbers(dask["sensor_model"]["camera"]), numbers(local["sensor_model"]["camera"]),
                                   rtol=0, atol=1e-9)
    monkeypatch.setenv("CAMSENSOR_DASK_WAIT_S", "1")
    assert main([*common, "--dask", f"tcp://127.0.0.1:{free_port()}", "--result", str(tmp_path / "x.json")]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in capsys.readouterr().err
