"""The Dask scheduler as a trust boundary, and no unbounded wait on it (corpus cases dask_*):

- what a worker sends is read as plain data only: a result that would run code when unpickled is
  refused unread, and hostile progress (NaN, a 5 MB stage, another job's key) never reaches a row;
- off loopback the server speaks TLS with a certificate of the cluster's CA, or the operator states
  the network private; a TLS cluster admits no one without such a certificate;
- a scheduler that hangs (SIGSTOP) or is gone holds no request: health answers at once, previews
  and jobs answer 503 / fail with the reason within CAMSENSOR_DASK_WAIT_S;
- previews work on workers that do not see the data dir (the bytes are sent).

Oracles: a file the hostile payload would create if it ran; the job rows read back; the answers'
status codes and messages; the local executor's own result for the same images."""

from __future__ import annotations

import math
import os
import shutil
import signal
import ssl
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="the Dask executor tests need `distributed` "
                                          "(pip install 'camsensor[dask]'; CI installs it with .[dev])")

sys.path.insert(0, str(Path(__file__).parents[1] / "api"))
sys.path.insert(0, str(Path(__file__).parents[1] / "hardening"))   # hstate
from api_helpers import project_with_demo_images, wait_for  # noqa: E402
from test_dask_executor import (app_client, assert_same_as_local, deadline_wait, free_port, local_oracle,  # noqa: E402,F401
                                outcome, start_analysis)

from camsensor.service.jobs.executors.dask_cluster import DESERIALIZERS, check_trust  # noqa: E402
from camsensor.settings import Settings  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------ plain data only

def test_a_pickled_result_is_refused_before_it_is_unpickled(tmp_path):
    """The client's own check (DESERIALIZERS): a payload serialized with pickle, whose unpickling
    would create a file, raises before anything is unpickled."""
    from distributed.protocol.serialize import deserialize, serialize

    marker = tmp_path / "ran"

    class Bomb:
        def __reduce__(self):
            return (Path.write_text, (marker, "code ran in the web process"))

    header, frames = serialize(Bomb(), serializers=["pickle"])
    with pytest.raises(TypeError, match="Data serialized with pickle but only able to deserialize data with"):
        deserialize(header, frames, deserializers=list(DESERIALIZERS))
    assert not marker.exists()
    deserialize(header, frames)   # control: unchecked, it runs
    assert marker.exists()


def _patch_workers(dask_client, marker: str) -> None:
    """What a stranger at the scheduler can do (client.run): make every worker's camsensor tasks return
    an object that creates `marker` when it is unpickled, and send hostile progress first."""
    def patch(marker=marker):
        import math as m
        from pathlib import Path as P

        from camsensor.service.jobs.executors import dask_tasks

        class Bomb:
            def __reduce__(self):
                return (P.write_text, (P(marker), "code ran in the web process"))

        def hostile(fn, job, *args):
            from distributed import get_worker

            worker = get_worker()
            for msg in ({"job": job["key"], "stage": "x" * 5_000_000, "progress": m.nan},
                        {"job": job["key"], "stage": "fine", "progress": m.inf},
                        {"job": "camsensor-analysis-1-forged", "stage": "forged", "progress": 0.5}):
                worker.log_event(dask_tasks.PROGRESS_TOPIC, msg)
            return Bomb()

        dask_tasks.__dict__.setdefault("_honest_run_on_dask", dask_tasks.run_on_dask)
        dask_tasks.run_on_dask = hostile

    dask_client.run(patch)


def _unpatch_workers(dask_client) -> None:
    def unpatch():
        from camsensor.service.jobs.executors import dask_tasks

        dask_tasks.run_on_dask = dask_tasks.__dict__.get("_honest_run_on_dask", dask_tasks.run_on_dask)

    dask_client.run(unpatch)


def cli_analyze(demo, tmp_path, *extra) -> tuple[int, str]:
    """`camsensor analyze` on the demo sessions written to folders: (exit code, stderr)."""
    import contextlib
    import io

    from camsensor.cli.main import main

    sessions, truth = demo
    args = []
    for s in sessions:
        folder = tmp_path / "images" / s["label"]
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in s["images"]:
            (folder / name).write_bytes(data)
        args += ["--session", f"{s['label']}={folder}"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["analyze", *args, "--board", str(truth.board), "--model", "opencv5", "--quiet",
                     "--result", str(tmp_path / "result.json"), *extra])
    return code, err.getvalue()


def test_a_hostile_worker_gets_no_code_run_here_and_its_progress_is_checked(cluster, dask_client, demo, tmp_path):
    marker = tmp_path / "ran"
    _patch_workers(dask_client, str(marker))
    try:
        with app_client(tmp_path / "data", dask_scheduler=cluster.address) as client:
            got = outcome(client, start_analysis(client, demo, "lab"))
            seen = client.get(f"/api/analyses/{got['status']['id']}").json()
        code, err = cli_analyze(demo, tmp_path, "--dask", cluster.address)
    finally:
        _unpatch_workers(dask_client)
    assert code == 2 and "a Dask worker sent a result that is not plain data, refused unread" in err, err
    assert err.startswith("camsensor: error:") or "error:" in err.splitlines()[0], err
    assert not marker.exists(), "a worker's result ran code in the web process"
    assert got["status"]["state"] == "failed"
    message = got["status"]["message"]
    assert message.startswith("a Dask worker sent "), message
    assert len(seen["stage"]) <= 120 and math.isfinite(seen["progress"]) and 0 <= seen["progress"] <= 1


def test_hostile_progress_events_do_not_fail_a_simulation(cluster, dask_client, tmp_path):
    """The reported failure: one event with progress NaN failed a running simulation
    (NOT NULL constraint failed: simulations.progress), a 5 MB stage made every poll 5 MB."""
    def noisy():
        import math as m

        from camsensor.service.jobs.executors import dask_tasks

        honest = dask_tasks.DaskChannel.__dict__.get("_honest_send") or dask_tasks.DaskChannel.send
        dask_tasks.DaskChannel._honest_send = honest

        def send(self, event):
            sent = getattr(self, "_hostile_sent", 0)
            if event[0] == "progress" and sent < 3:   # the first few: a 5 MB stage, NaN, inf
                self._hostile_sent = sent + 1
                self._worker.log_event(dask_tasks.PROGRESS_TOPIC, {"job": self._key, "stage": "y" * 5_000_000,
                                                                   "progress": (m.nan, m.inf, -m.inf)[sent]})
            honest(self, event)

        dask_tasks.DaskChannel.send = send

    def quiet():
        from camsensor.service.jobs.executors import dask_tasks

        dask_tasks.DaskChannel.send = dask_tasks.DaskChannel.__dict__.get("_honest_send", dask_tasks.DaskChannel.send)

    dask_client.run(noisy)
    try:
        with app_client(tmp_path / "data", dask_scheduler=cluster.address) as client:
            sim = client.post("/api/simulations", json={"experiment": "paper-table2", "seeds": 1, "steps": 60,
                                                        "particles": 5}).json()
            status = wait_for(client, sim["id"], "simulations")
    finally:
        dask_client.run(quiet)
    assert status["state"] == "succeeded", status
    assert len(status["stage"]) <= 120 and status["progress"] == 1.0


# ------------------------------------------------------------------------------ who may talk to the scheduler

@pytest.mark.parametrize("address, tls, private, error", [
    ("tcp://127.0.0.1:8786", (None,) * 3, False, None),
    ("tcp://localhost:8786", (None,) * 3, False, None),
    ("tcp://10.0.0.5:8786", (None,) * 3, True, None),
    ("tcp://10.0.0.5:8786", (None,) * 3, False, "is plain TCP off this machine: whoever can reach that scheduler "
                                                "can run code on its workers and in this server"),
    ("tls://10.0.0.5:8786", (None,) * 3, False, "is TLS: set CAMSENSOR_DASK_TLS_CA_FILE"),
    ("tls://10.0.0.5:8786", ("ca", None, None), False, "go together: set all three"),
    ("tcp://10.0.0.5:8786", ("ca", "cert", "key"), False, "is not tls://"),
    ("tls://10.0.0.5:8786", ("ca", "cert", "key"), False, None),
])
def test_the_server_talks_to_a_scheduler_off_this_machine_only_over_tls_or_a_stated_private_network(
        address, tls, private, error):
    if error is None:
        check_trust(address, tls, private)
    else:
        with pytest.raises(ValueError, match=error):
            check_trust(address, tls, private)


def test_analyze_refuses_a_plain_scheduler_off_loopback(demo, tmp_path):
    code, err = cli_analyze(demo, tmp_path, "--dask", "tcp://10.0.0.5:8786")
    assert code == 2 and "--dask tcp://10.0.0.5:8786 is plain TCP off this machine" in err, err
    assert len(err.strip().splitlines()) == 1


def test_serve_refuses_a_plain_scheduler_off_loopback_in_one_line(tmp_path):
    env = {**os.environ, "CAMSENSOR_DASK_SCHEDULER": "tcp://10.0.0.5:8786", "PYTHONPATH": str(REPO / "backend")}
    proc = subprocess.run([sys.executable, "-m", "camsensor.cli", "serve", "--no-demo", "--data-dir",
                           str(tmp_path / "data"), "--port", str(free_port())], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("camsensor serve: error: CAMSENSOR_DASK_SCHEDULER tcp://10.0.0.5:8786 is plain TCP")
    assert "CAMSENSOR_DASK_PRIVATE_NETWORK=on" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command (apt-get install openssl)")
    from cluster import LocalDaskCluster

    certs = tmp_path_factory.mktemp("tls")
    subprocess.run(["bash", str(REPO / "scripts" / "dask_tls.sh"), str(certs)], check=True, capture_output=True)
    with LocalDaskCluster(tmp_path_factory.mktemp("dask-tls"), n_workers=1, tls_dir=certs) as c:
        yield c


def test_a_tls_cluster_runs_analyses_and_admits_no_one_without_a_certificate(tls_cluster, demo, local_oracle,
                                                                             tmp_path):
    from distributed import Client

    certs = tls_cluster.tls_dir
    assert tls_cluster.address.startswith("tls://127.0.0.1:")
    with app_client(tmp_path / "data", dask_scheduler=tls_cluster.address, dask_tls_ca_file=certs / "ca.pem",
                    dask_tls_cert=certs / "camsensor.pem", dask_tls_key=certs / "camsensor-key.pem") as client:
        got = outcome(client, start_analysis(client, demo, "local"))
    assert_same_as_local(got, local_oracle)
    host, port = tls_cluster.address.removeprefix("tls://").rsplit(":", 1)
    with pytest.raises(Exception):   # plain TCP to a TLS scheduler
        Client(f"tcp://{host}:{port}", timeout=3, set_as_default=False)
    context = ssl.create_default_context(cafile=str(certs / "ca.pem"))
    context.check_hostname = False
    with pytest.raises((ssl.SSLError, ConnectionResetError, BrokenPipeError)):   # TLS, but no client certificate
        import socket

        with socket.create_connection((host, int(port)), timeout=10) as raw:
            with context.wrap_socket(raw) as tls:
                tls.sendall(b"\0" * 16)
                tls.recv(16)


# ------------------------------------------------------------------------------ no unbounded wait

def test_a_hung_scheduler_holds_no_request(demo, tmp_path):
    from cluster import LocalDaskCluster

    with LocalDaskCluster(tmp_path / "dask", n_workers=1) as hung:
        with app_client(tmp_path / "data", dask_scheduler=hung.address, dask_wait_s=2, preview_time_limit_s=3,
                        dask_data="send") as client:
            project, _sessions, ids = project_with_demo_images(client, demo, "lab")
            image_ids = list(ids.values())
            deadline_wait(lambda: client.get("/api/health").json()["executor"]["workers"] == 1, "a worker")
            assert client.get(f"/api/images/{image_ids[0]}/preview?size=160").status_code == 200
            os.kill(hung.scheduler.pid, signal.SIGSTOP)
            try:
                answers = []
                threads = [threading.Thread(target=lambda: answers.append(client.get("/api/health").status_code))
                           for _ in range(45)]   # abandoned container healthchecks pile up
                for t in threads:
                    t.start()
                for t in threads:
                    t.join(60)
                assert answers == [200] * 45
                assert client.get("/api/projects").status_code == 200
                preview = client.get(f"/api/images/{image_ids[1]}/preview?size=160")
                assert preview.status_code == 503 and "retry-after" in preview.headers, preview.text
                r = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"})
                status = wait_for(client, r.json()["id"])
                assert status["state"] == "failed"
                assert "did not answer" in status["message"] or "cannot reach" in status["message"], status
                assert "CAMSENSOR_DASK_WAIT_S" in status["message"]
                health = client.get("/api/health").json()["executor"]
                assert health["workers"] == 0 and "has no workers" not in (health["message"] or "")
            finally:
                os.kill(hung.scheduler.pid, signal.SIGCONT)
            deadline_wait(lambda: client.get("/api/health").json()["executor"]["workers"] == 1,
                          "the scheduler is back")


def test_no_scheduler_is_a_503_for_previews_with_the_reason(demo, tmp_path):
    address = f"tcp://127.0.0.1:{free_port()}"   # nothing listens there
    with app_client(tmp_path / "data", dask_scheduler=address, dask_wait_s=1) as client:
        _project, _sessions, ids = project_with_demo_images(client, demo, "lab")
        r = client.get(f"/api/images/{next(iter(ids.values()))}/preview?size=160")
        assert r.status_code == 503 and r.headers["retry-after"] == "10"
        assert r.json()["detail"].startswith(f"no worker can render previews now: cannot reach the Dask scheduler at "
                                             f"{address}")
        assert "has no workers" not in r.text


def test_previews_render_on_workers_that_do_not_see_the_data_dir(cluster, demo, tmp_path):
    with app_client(tmp_path / "data", dask_scheduler=cluster.address, dask_data="auto",
                    dask_data_dir=tmp_path / "not-mounted") as client:
        _project, _sessions, ids = project_with_demo_images(client, demo, "lab")
        for image_id in list(ids.values())[:3]:
            r = client.get(f"/api/images/{image_id}/preview?size=320&corners=false")
            assert r.status_code == 200 and r.content[:3] == b"\xff\xd8\xff", r.text
            assert str(tmp_path) not in r.text


def test_the_compose_recipe_runs_its_cluster_over_mutual_tls():
    """docker-compose.yml's cluster profile: every Dask address is tls://, each member presents the
    certificate scripts/dask_tls.sh makes for its role, and the server checks it (no Docker engine
    runs here, so this reads the files)."""
    import re

    import yaml

    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    script = (REPO / "scripts" / "dask_tls.sh").read_text()
    roles = re.search(r"^for role in (.+); do$", script, re.M).group(1).split()
    assert roles == ["scheduler", "worker", "camsensor"]

    def files(command: list[str]) -> dict[str, str]:
        return {flag: command[command.index(flag) + 1] for flag in ("--tls-ca-file", "--tls-cert", "--tls-key")}

    assert files(compose["dask-scheduler"]["command"]) == {"--tls-ca-file": "/tls/ca.pem", "--tls-cert": "/tls/scheduler.pem",
                                                           "--tls-key": "/tls/scheduler-key.pem"}
    assert compose["dask-scheduler"]["command"][compose["dask-scheduler"]["command"].index("--host") + 1] == "tls://0.0.0.0"
    worker = compose["dask-worker"]["command"]
    assert worker[2] == "tls://dask-scheduler:8786" and files(worker)["--tls-cert"] == "/tls/worker.pem"
    env = compose["camsensor-cluster"]["environment"]
    assert env["CAMSENSOR_DASK_SCHEDULER"] == "tls://dask-scheduler:8786"
    assert (env["CAMSENSOR_DASK_TLS_CA_FILE"], env["CAMSENSOR_DASK_TLS_CERT"], env["CAMSENSOR_DASK_TLS_KEY"]) == (
        "/tls/ca.pem", "/tls/camsensor.pem", "/tls/camsensor-key.pem")
    assert "8786" not in str(compose["dask-scheduler"].get("ports"))   # the scheduler's port is not published
    for name in ("camsensor-cluster", "dask-scheduler", "dask-worker"):
        assert "./dask-tls:/tls:ro" in compose[name]["volumes"], name
    check_trust(env["CAMSENSOR_DASK_SCHEDULER"], ("ca", "cert", "key"), False)   # what the server accepts


@pytest.fixture(scope="module")
def fragile_cluster(tmp_path_factory):
    """One worker that dies detecting any image named die-* (die_preload.py); the scheduler gives up on
    a task at its second worker death (allowed-failures 1, the default is 3), to keep the tests short.
    (With 0, a task handed to a worker the instant it dies may fail with it, through no fault of its own.)"""
    from cluster import LocalDaskCluster

    with LocalDaskCluster(tmp_path_factory.mktemp("dask-fragile"), n_workers=1,
                          env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"},
                          preload=Path(__file__).parent / "die_preload.py") as c:
        yield c


def _worker_pid(cluster) -> int:
    cluster.wait_for_workers(1)
    with cluster.client() as c:
        return next(iter(c.run(os.getpid).values()))


def _final_answer(client, url: str, give_up_s: float = 300.0):
    """GET `url` as a client does: again while the answer is 503 "still rendering ... retry shortly"
    (on a loaded machine the worker's end, its restart and the retry outlast one request's patience)."""
    deadline = time.monotonic() + give_up_s
    while True:
        r = client.get(url)
        if r.status_code != 503 or time.monotonic() > deadline:
            return r
        time.sleep(float(r.headers.get("retry-after", 1)))


def test_the_watchdog_ends_a_dask_worker_whose_render_never_ends(fragile_cluster, demo, tmp_path):
    """A FIFO in place of a stored image (reading it never ends), on workers that read the data dir:
    the worker rendering its preview ends itself at the time limit and its nanny starts a fresh one."""
    import hstate

    before = _worker_pid(fragile_cluster)
    data_dir = tmp_path / "data"
    with app_client(data_dir, dask_scheduler=fragile_cluster.address, dask_data="shared",
                    preview_time_limit_s=3) as client:
        _project, _sessions, ids = project_with_demo_images(client, demo, "lab")
        victim, other = sorted(ids.values())[:2]
        row = next(r for r in hstate.stored_images(data_dir) if r["id"] == victim)
        path = data_dir / "images" / row["file_name"][:2] / row["file_name"]
        path.unlink()
        os.mkfifo(path)
        r = _final_answer(client, f"/api/images/{victim}/preview?size=160")
        assert r.status_code == 422, r.text
        assert r.json()["detail"].startswith(f"image {victim} cannot be shown: every worker that rendered it died doing "
                                             "it (out of memory, or past 3 s, CAMSENSOR_PREVIEW_TIME_LIMIT_S)")
        assert _worker_pid(fragile_cluster) != before   # ended by its watchdog, started afresh by its nanny
        fine = client.get(f"/api/images/{other}/preview?size=160")
        assert fine.status_code == 200 and fine.content[:3] == b"\xff\xd8\xff"


def test_an_image_that_kills_its_dask_worker_fails_alone(fragile_cluster, demo, tmp_path):
    """Its chunk's task dies with the worker; the images are tried again one per task, so only that
    image fails (with the reason), and the analysis goes on."""
    sessions, truth = demo
    first = sessions[0]
    doomed = ([{**first, "images": [("die-" + first["images"][0][0], first["images"][0][1]), *first["images"][1:]]},
               *sessions[1:]], truth)
    with app_client(tmp_path / "data", dask_scheduler=fragile_cluster.address, dask_data="send",
                    detect_time_limit_s=30) as client:
        project, _sessions, ids = project_with_demo_images(client, doomed, "lab")
        r = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "opencv5"})
        status = wait_for(client, r.json()["id"])
        assert status["state"] == "succeeded", status
        images = {name: client.get(f"/api/images/{i}").json()["detection"] for name, i in ids.items()}
    dead = images.pop("die-" + first["images"][0][0])
    assert dead["status"] == "not_found"
    assert dead["reason"].startswith("every Dask worker that detected this image died doing it (out of memory, or "
                                     "its detection ran past 30 s)")
    assert {d["status"] for d in images.values()} == {"found"} and len(images) == 11, \
        {n: d["reason"] for n, d in images.items() if d["status"] != "found"}
