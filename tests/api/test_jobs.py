"""Jobs: exclusion + re-run reuses cached detections; cancel; a restart finds interrupted jobs;
an analysis that cannot run ends `failed` with the pipeline's reason."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from api_helpers import create_project, create_session, project_with_demo_images, upload, wait_for
from camsensor.store import repo

INTERRUPTED = "the server stopped while this analysis was running; re-run it"


def test_exclude_and_rerun_reuses_cached_detections(client, demo):
    project, _sessions, ids = project_with_demo_images(client, demo)
    first = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    assert wait_for(client, first["id"])["state"] == "succeeded"
    store = client.app.state.store
    with store.connect() as conn:
        detected_at = repo.detection_times(conn, list(ids.values()))
    assert len(detected_at) == 12

    name = sorted(ids)[0]
    r = client.patch(f"/api/images/{ids[name]}", json={"excluded": True})
    assert r.status_code == 200 and r.json()["excluded"] is True
    r = client.post(f"/api/analyses/{first['id']}/rerun")
    assert r.status_code == 202
    second = r.json()
    assert second["rerun_of"] == first["id"] and second["options"] == first["options"]
    done = wait_for(client, second["id"])
    assert done["state"] == "succeeded", done

    # No re-detection: every detection came from the cache, and the cache rows are untouched.
    assert done["detections"] == {"computed": 0, "cached": 12}
    with store.connect() as conn:
        assert repo.detection_times(conn, list(ids.values())) == detected_at
    rows = {row["name"]: row for row in client.get(f"/api/analyses/{second['id']}/result").json()["images"]}
    assert rows[name]["excluded"] is True and rows[name]["used"] is False
    assert rows[name]["reason"] == "excluded by the user"
    assert sum(row["used"] for row in rows.values()) == 11
    # The first result is unchanged (results are immutable).
    first_rows = client.get(f"/api/analyses/{first['id']}/result").json()["images"]
    assert sum(row["used"] for row in first_rows) == 12


def test_cancel(client, demo):
    project, _sessions, _ids = project_with_demo_images(client, demo)
    analysis = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    r = client.post(f"/api/analyses/{analysis['id']}/cancel")
    if r.status_code == 409:   # it finished first: that is the only other legal outcome
        assert r.json()["detail"] == f"analysis {analysis['id']} has already ended (succeeded); nothing to cancel"
        pytest.skip("the analysis ended before the cancel reached it: the cancel path was not exercised")
    assert r.status_code == 200 and r.json()["state"] == "cancelled" and r.json()["message"] == "cancelled by the user"
    assert wait_for(client, analysis["id"])["state"] == "cancelled"
    assert client.get(f"/api/analyses/{analysis['id']}/result").json() == {
        "detail": f"analysis {analysis['id']} has no result: it was cancelled"}
    # A later analysis still works, so the cancelled job left the pool healthy.
    again = client.post(f"/api/analyses/{analysis['id']}/rerun").json()
    assert wait_for(client, again["id"])["state"] == "succeeded"
    assert client.get(f"/api/analyses/{analysis['id']}").json()["state"] == "cancelled"


def test_restart_marks_running_jobs_interrupted_and_rerun_works(make_client, demo):
    with make_client(detect_on_upload=False) as client:
        project, _sessions, _ids = project_with_demo_images(client, demo)
        store = client.app.state.store
        with store.connect() as conn:   # a job that was running when the server died
            analysis = repo.create_analysis(conn, project["id"], {"model": "paper"})
            assert repo.start_analysis(conn, analysis["id"])
            repo.set_progress(conn, analysis["id"], "calibrate", 0.4)
        assert client.get(f"/api/analyses/{analysis['id']}").json()["state"] == "running"

    with make_client() as client:   # the next server on the same data dir
        status = client.get(f"/api/analyses/{analysis['id']}").json()
        assert status["state"] == "interrupted" and status["message"] == INTERRUPTED
        assert status["finished_utc"]
        assert client.get(f"/api/analyses/{analysis['id']}/result").json() == {
            "detail": f"analysis {analysis['id']} has no result: it was interrupted: {INTERRUPTED}"}
        r = client.post(f"/api/analyses/{analysis['id']}/rerun")
        assert r.status_code == 202
        done = wait_for(client, r.json()["id"])
        assert done["state"] == "succeeded", done
        assert done["detections"] == {"computed": 12, "cached": 0}   # detect_on_upload was off


def _blank_png(seed: int) -> bytes:
    gray = np.full((480, 640), 128, np.uint8)
    gray[seed, seed] = 0   # distinct content, so none is a duplicate
    return cv2.imencode(".png", gray)[1].tobytes()


def test_analysis_without_a_usable_image_fails_with_the_reason(client, demo):
    _sessions, truth = demo
    project = create_project(client)
    session = create_session(client, project["id"], "60-90cm", [60, 90], truth.board.to_dict())
    assert upload(client, session["id"], [(f"blank{i}.png", _blank_png(i)) for i in range(3)])["stored"] == 3
    analysis = client.post(f"/api/projects/{project['id']}/analyses", json={}).json()
    done = wait_for(client, analysis["id"])
    assert done["state"] == "failed"
    assert done["message"].startswith("only 0 usable images (need at least 3): 3 x ")
    assert client.get(f"/api/analyses/{analysis['id']}/result").json() == {
        "detail": f"analysis {analysis['id']} has no result: it failed: {done['message']}"}
    images = client.get(f"/api/sessions/{session['id']}/images").json()
    assert {img["detection"]["status"] for img in images} == {"not_found"}
    assert all(img["detection"]["reason"] for img in images)


def test_detections_go_out_in_chunks_and_every_image_gets_its_own_row(tmp_path):
    """40 stored images (one of them not an image) on 2 workers: 2 images per worker task
    (file_detection.chunk_size). Oracle: detecting each file alone in this process (detect_image's
    own path); every image must get its row, the broken one its reason."""
    import hashlib
    import shutil
    from pathlib import Path

    from camsensor.service.jobs.file_detection import chunk_size
    from camsensor.core.board import BoardSpec
    from camsensor.core.detection import Detection, detect_bytes
    from camsensor.service.jobs import JobRunner
    from camsensor.store import Store

    board = BoardSpec.chessboard(9, 6, 25)
    sources = sorted((Path(__file__).resolve().parents[1] / "data" / "opencv_left_right").glob("*.jpg"))
    store = Store(tmp_path / "data")
    store.initialise()
    runner = JobRunner(store, 2)
    try:
        with store.connect() as conn:
            session = repo.create_session(conn, repo.create_project(conn, "chunks")["id"], "s", None, board)
            images = []
            for k in range(40):
                file_name = f"{k:08d}.jpg"
                target = store.files.path(file_name)
                target.parent.mkdir(parents=True, exist_ok=True)
                if k == 17:
                    target.write_bytes(b"\xff\xd8 not a jpeg")
                else:
                    shutil.copyfile(sources[k % len(sources)], target)
                image = repo.add_image(conn, session["id"], name=f"img{k}.jpg", file_name=file_name,
                                       sha256=hashlib.sha256(file_name.encode()).hexdigest(), fmt="jpeg",
                                       width_px=640, height_px=480, size_bytes=target.stat().st_size)[1]
                images.append((image["id"], file_name, image["name"]))
        assert chunk_size(len(images), 2) == 2
        futures = runner.detect_session_now(session["id"])   # the session's undetected images, in order
        assert len(futures) == 40 and len(set(futures)) == 20           # two images per task
        # still in flight (a fresh pool's workers take ~0.3 s to start): the same futures, nothing new
        assert runner._detect(images[:3], board)[:2] == futures[:2]
        for f in futures:
            f.result(timeout=120)
        with store.connect() as conn:
            cached = repo.cached_detections(conn, [i for i, _, _ in images], repo.board_key(board))
        assert len(cached) == 40
        for image_id, file_name, name in images:
            stored = Detection.from_dict(cached[image_id])
            alone = detect_bytes(store.files.path(file_name).read_bytes(), board, name=name)
            assert stored.found == alone.found and stored.reason == alone.reason, name
            assert np.array_equal(stored.corners_px, alone.corners_px), name
        assert not Detection.from_dict(cached[images[17][0]]).found
    finally:
        runner.shutdown()
        store.close()


def test_the_same_photo_in_two_sessions_counts_once(client, demo):
    """A photo uploaded to two sessions of a project (a session already refuses its own
    duplicates) is used once, like the CLI does: the later copy is listed with the reason."""
    project, sessions, _ids = project_with_demo_images(client, demo)
    near = demo[0][0]
    name, data = near["images"][0]
    answer = upload(client, sessions[-1]["id"], [("copy-of-near.png", data)])
    assert answer["stored"] == 1
    analysis = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    done = wait_for(client, analysis["id"])
    assert done["state"] == "succeeded", done
    assert done["detections"]["computed"] + done["detections"]["cached"] == 12   # the copy is not detected
    rows = {row["name"]: row for row in client.get(f"/api/analyses/{analysis['id']}/result").json()["images"]}
    assert rows["copy-of-near.png"]["used"] is False
    assert rows["copy-of-near.png"]["reason"] == f"same content as {name} (duplicate file)"
    assert rows[name]["used"] is True and rows[name]["session"] == near["label"]
    assert sum(row["used"] for row in rows.values()) == 12
