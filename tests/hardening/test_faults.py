"""Faults: a real `camsensor serve` killed with SIGKILL mid-upload and mid-analysis, then
restarted on the same data dir; a full disk; an unwritable data dir.

After a kill and restart: `PRAGMA integrity_check` is ok; every image the server
acknowledged (a 200 answer) is there with its name and the exact uploaded bytes (sha256);
every image row has its file and every file under images/ has a row (no half-written or
orphaned file is visible); tmp/ is empty; the killed analysis is `interrupted` with its
reason and re-runs to success; the worker processes of the killed server exit by
themselves; the data-dir lock (an flock, released by the kernel with the process) does not
block the restart.

How the disk faults are made (we run as root, so permission bits stop nothing):
- full disk: the data dir on a real 4 MB tmpfs (needs mount privileges; skipped without);
  and, always, ENOSPC injected into TempFile.write of an in-process app (monkeypatch).
- unwritable data dir: a path under a regular file (ENOTDIR), a read-only tmpfs, and an
  existing data dir bind-mounted read-only (the last two need mount privileges).
"""

from __future__ import annotations

import errno
import subprocess
import sys
import threading
import time

import httpx
import pytest

import corpus
import hstate
from realserver import RealServer, group_pids

pytestmark = pytest.mark.slow
TIMEOUT = httpx.Timeout(60.0)
DEADLINE_S = 120


def create_session(client: httpx.Client, label="60-90cm", name="Faults") -> tuple[int, int]:
    project = client.post("/api/projects", json={"name": name}).json()
    session = client.post(f"/api/projects/{project['id']}/sessions",
                          json={"label": label, "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
    return project["id"], session["id"]


def images(n: int, offset: int = 0) -> list[tuple[str, bytes]]:
    views = corpus.good_views()
    return [(f"img{offset + k:03d}.png", corpus.variant(views[k % len(views)], offset + k)) for k in range(n)]


def check_store_after_restart(data_dir, acknowledged: dict[int, tuple[str, str]], uploaded_hashes: set[str]):
    assert hstate.integrity_check(data_dir) == "ok"
    rows = hstate.stored_images(data_dir)
    by_id = {r["id"]: r for r in rows}
    for image_id, (name, digest) in acknowledged.items():      # acknowledged before the kill: intact
        assert image_id in by_id, name
        assert (by_id[image_id]["name"], by_id[image_id]["sha256"], by_id[image_id]["file_sha256"]) == (
            name, digest, digest)
    for r in rows:                                             # nothing half-written is visible
        assert r["file_sha256"] == r["sha256"] and r["sha256"] in uploaded_hashes, r
    on_disk = set(hstate.file_hashes(data_dir))
    assert on_disk == {f"{r['file_name'][:2]}/{r['file_name']}" for r in rows}   # no file without a row
    assert hstate.temp_files(data_dir) == []


def wait_group_gone(pgid: int) -> list[int]:
    deadline = time.monotonic() + DEADLINE_S
    while (alive := group_pids(pgid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return alive


def test_sigkill_in_the_middle_of_an_upload(tmp_path):
    data_dir = tmp_path / "data"
    server = RealServer(data_dir, env={"CAMSENSOR_DETECT_ON_UPLOAD": "off"}).start()
    try:
        client = httpx.Client(base_url=server.url, timeout=TIMEOUT)
        _pid, sid = create_session(client)
        acknowledged, uploaded = {}, set()
        for batch in range(3):                                 # three acknowledged uploads of 4 images
            files = images(4, offset=4 * batch)
            answer = client.post(f"/api/sessions/{sid}/images", files=[("files", f) for f in files]).json()
            assert answer["stored"] == 4, answer
            for (name, data), item in zip(files, answer["results"]):
                acknowledged[item["image_id"]] = (name, hstate.sha256(data))
                uploaded.add(hstate.sha256(data))

        slow = images(30, offset=100)                          # then a slow client with 30 more
        uploaded |= {hstate.sha256(d) for _, d in slow}
        body, content_type = corpus.multipart_body([(n.encode(), d) for n, d in slow])
        half_sent = threading.Event()
        outcome = {}

        def trickle():
            for k in range(0, len(body), 32 * 1024):
                if k > len(body) // 2:
                    half_sent.set()
                yield body[k:k + 32 * 1024]
                time.sleep(0.01)

        def send():
            try:
                outcome["response"] = httpx.post(f"{server.url}/api/sessions/{sid}/images", content=trickle(),
                                                 headers={"content-type": content_type}, timeout=TIMEOUT)
            except httpx.HTTPError as exc:
                outcome["error"] = exc

        sender = threading.Thread(target=send, daemon=True)
        sender.start()
        assert half_sent.wait(DEADLINE_S)
        server.kill()                                          # SIGKILL, mid-request
        sender.join(DEADLINE_S)
        assert "response" not in outcome                       # never acknowledged
        print(f"at the kill: {len(hstate.temp_files(data_dir))} partial upload(s) in tmp/, "
              f"{len(hstate.stored_images(data_dir)) - len(acknowledged)} image(s) of the slow request committed")
        lock_owner = (data_dir / "server.lock").read_text()
        assert lock_owner == str(server.proc.pid)              # the dead server's pid is still in the file

        restarted = RealServer(data_dir, port=server.port, env={"CAMSENSOR_DETECT_ON_UPLOAD": "off"}).start()
        try:
            check_store_after_restart(data_dir, acknowledged, uploaded)
            listed = httpx.get(f"{restarted.url}/api/sessions/{sid}/images", timeout=TIMEOUT).json()
            assert {i["id"] for i in listed} >= set(acknowledged)
            for image_id, (_name, digest) in list(acknowledged.items())[:3]:
                served = httpx.get(f"{restarted.url}/api/images/{image_id}/file", timeout=TIMEOUT)
                assert hstate.sha256(served.content) == digest
            # the interrupted upload can simply be sent again: what was stored is a duplicate, the rest stored
            answer = httpx.post(f"{restarted.url}/api/sessions/{sid}/images",
                                files=[("files", f) for f in slow], timeout=TIMEOUT).json()
            assert answer["stored"] + answer["duplicate"] == len(slow) and answer["rejected"] == 0
            assert (data_dir / "server.lock").read_text() == str(restarted.proc.pid)
        finally:
            restarted.stop()
    finally:
        server.stop()


def test_sigkill_in_the_middle_of_an_analysis(tmp_path):
    data_dir = tmp_path / "data"
    env = {"CAMSENSOR_DETECT_ON_UPLOAD": "off"}   # the job detects all 24 images itself: a few seconds of work
    server = RealServer(data_dir, env=env).start()
    try:
        client = httpx.Client(base_url=server.url, timeout=TIMEOUT)
        pid, sid = create_session(client)
        files = images(24)
        answer = client.post(f"/api/sessions/{sid}/images", files=[("files", f) for f in files]).json()
        assert answer["stored"] == 24, answer
        acknowledged = {item["image_id"]: (name, hstate.sha256(data))
                        for (name, data), item in zip(files, answer["results"])}
        analysis = client.post(f"/api/projects/{pid}/analyses", json={"model": "paper"}).json()
        status = hstate.wait_for(lambda i: client.get(f"/api/analyses/{i}").json(), analysis["id"],
                                 until=("running", *hstate.TERMINAL))
        assert status["state"] == "running", status
        assert len(group_pids(server.proc.pid)) >= 2           # the server and its worker(s)
        server.kill()
        assert wait_group_gone(server.proc.pid) == []          # workers notice and exit: no orphans

        restarted = RealServer(data_dir, port=server.port, env=env).start()
        try:
            check_store_after_restart(data_dir, acknowledged, {d for _, d in acknowledged.values()})
            c2 = httpx.Client(base_url=restarted.url, timeout=TIMEOUT)
            status = c2.get(f"/api/analyses/{analysis['id']}").json()
            assert (status["state"], status["message"]) == (
                "interrupted", "the server stopped while this analysis was running; re-run it")
            assert c2.get(f"/api/analyses/{analysis['id']}/result").json() == {
                "detail": f"analysis {analysis['id']} has no result: it was interrupted: {status['message']}"}
            rerun = c2.post(f"/api/analyses/{analysis['id']}/rerun")
            assert rerun.status_code == 202
            done = hstate.wait_for(lambda i: c2.get(f"/api/analyses/{i}").json(), rerun.json()["id"])
            assert done["state"] == "succeeded", done
            assert c2.get(f"/api/analyses/{done['id']}/result").json()["sensor_model"]["calibration"][
                "n_images_used"] == 24
        finally:
            restarted.stop()
    finally:
        server.stop()


# --------------------------------------------------------------------------- disks

def serve_once(data_dir) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "camsensor.cli", "serve", "--port", "1", "--data-dir", str(data_dir),
                           "--no-demo"], capture_output=True, text=True, timeout=DEADLINE_S)


def assert_one_line_exit_2(proc, message):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"camsensor serve: error: {message}"


def test_data_dir_under_a_file_is_a_clear_error(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    proc = serve_once(tmp_path / "file" / "data")
    assert_one_line_exit_2(proc, f"cannot use data dir {tmp_path / 'file' / 'data'}: Not a directory")


@pytest.fixture
def mount(tmp_path):
    """mount(target, *options) -> mounts (tmpfs or bind), unmounted at the end; skips without privileges."""
    mounted = []

    def do(target, *args):
        target.mkdir(parents=True, exist_ok=True)
        proc = subprocess.run(["mount", *args, str(target)], capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount here ({proc.stderr.strip()})")
        mounted.append(target)

    yield do
    for target in reversed(mounted):
        subprocess.run(["umount", "-l", str(target)], capture_output=True)


def test_read_only_data_dirs_are_a_clear_error(tmp_path, mount):
    ro = tmp_path / "ro"
    mount(ro, "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs")
    assert_one_line_exit_2(serve_once(ro / "data"), f"cannot use data dir {ro / 'data'}: Read-only file system")

    existing = tmp_path / "existing"
    from camsensor.store import Store

    store = Store(existing)
    store.initialise()
    store.close()
    mount(existing, "--bind", str(existing))
    mount(existing, "-o", "remount,bind,ro")
    assert_one_line_exit_2(serve_once(existing), f"cannot open the database {existing / 'camsensor.sqlite3'}: "
                                                 "unable to open database file (is the data dir writable?)")


def test_full_disk_gives_507_and_the_server_stays_up(tmp_path, mount):
    small = tmp_path / "small"
    mount(small, "-t", "tmpfs", "-o", "size=4m", "tmpfs")
    server = RealServer(small / "data", env={"CAMSENSOR_DETECT_ON_UPLOAD": "off"})
    server.log_path = tmp_path / "server.log"
    server.start()
    try:
        client = httpx.Client(base_url=server.url, timeout=TIMEOUT)
        _pid, sid = create_session(client)
        import cv2
        import numpy as np

        rng = np.random.default_rng(0)   # incompressible pictures: ~150 KB each
        statuses, answer = [], None
        for k in range(60):              # 4 MB fill up long before 60 x 150 KB
            data = cv2.imencode(".png", rng.integers(0, 255, (360, 420), dtype=np.uint8))[1].tobytes()
            r = client.post(f"/api/sessions/{sid}/images", files=[("files", (f"noise{k}.png", data))])
            statuses.append(r.status_code)
            if r.status_code != 200:
                answer = r
                break
        assert answer is not None and answer.status_code == 507, statuses
        detail = answer.json()["detail"]
        assert detail.startswith("the server cannot store the upload (") and detail.endswith(
            "); earlier files of this request may be stored: list the session's images to see which"), detail
        assert any(reason in detail for reason in ("No space left on device", "database or disk is full")), detail
        assert client.get("/api/health").json()["status"] == "ok"            # still up, still reading
        listed = client.get(f"/api/sessions/{sid}/images").json()
        assert len(listed) == statuses.count(200)
        server_rows = hstate.stored_images(small / "data")
        assert all(r["file_sha256"] == r["sha256"] for r in server_rows)
        assert hstate.temp_files(small / "data") == []
        assert server.proc.poll() is None
    finally:
        server.stop()
    assert hstate.integrity_check(small / "data") == "ok"


def test_disk_full_while_streaming_an_upload_in_process(client, world, unchanged, monkeypatch):
    """ENOSPC injected into the temporary-file writer (no privileges needed): 507, nothing changes."""
    from camsensor.store import files

    def full(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.TempFile, "write", full)
    body, ct = corpus.multipart_body([(b"new.png", corpus.good_views()[4])])
    r = client.post(f"/api/sessions/{world['session']['id']}/images", content=body, headers={"content-type": ct})
    assert (r.status_code, r.json()["detail"]) == (
        507, "the server cannot store the upload (No space left on device); earlier files of this request may be "
             "stored: list the session's images to see which")


def test_database_full_elsewhere_is_a_507_not_a_500(client, world, unchanged, monkeypatch):
    """SQLite's 'database or disk is full' on any write (here: creating a project) becomes a readable 507."""
    import sqlite3

    from camsensor.store import repo

    def full(*args, **kwargs):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(repo, "create_project", full)
    r = client.post("/api/projects", json={"name": "more"})
    assert (r.status_code, r.json()["detail"]) == (
        507, "the server cannot write to its data dir (database or disk is full); nothing was changed: free disk "
             "space (or make the data dir writable) and retry")
