"""The worker side and the single writer: tasks report through a channel and return plain data; the
runner, in the web process, checks and stores it; cancel is its own signal; the watchdog fails only
the image it stopped.

Oracles: the job's own row in a real SQLite store read back after each step; the detector run in
this process on the same files; known stand-ins for hostile input (a FIFO in place of a stored
image: a read that never ends, as a decode bomb looks to the watchdog)."""

from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from concurrent.futures import Future

import numpy as np
import pytest

from camsensor.core.board import BoardSpec
from camsensor.core.detection import Detection
from camsensor.core.synthetic import DEMO_BOARD, default_camera, encode_png, exact_views, random_poses, render_board_image
from camsensor.service.jobs import JobRunner
from camsensor.service.jobs.analysis_task import analyse, detect_image
from camsensor.service.jobs.channel import Cancelled, Channel, progress_event
from camsensor.service.jobs.executors.base import Executor, RunningJob
from camsensor.service.jobs.executors.local import LocalExecutor
from camsensor.service.jobs.outcome import BadOutcome, encode, read_analysis_result, read_detections, read_document
from camsensor.store import Store, job_state, repo

BOARD = BoardSpec.chessboard(9, 6, 20)
DEADLINE_S = 120


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path / "data")
    s.initialise()
    yield s
    s.close()


def _project_with_detections(conn, n_images: int = 6) -> int:
    """A project whose images already have cached detections (exact synthetic corners)."""
    camera = default_camera("paper")
    poses = random_poses(BOARD, camera, (0.5, 1.0), n_images, np.random.default_rng(3))
    project = repo.create_project(conn, "cancel")
    session = repo.create_session(conn, project["id"], "60-100cm", (60.0, 100.0), BOARD)
    for k, (_obj_m, corners_px, ids) in enumerate(exact_views(camera, BOARD, poses)):
        name = f"view{k}.png"
        image = repo.add_image(conn, session["id"], name=name, file_name=f"{k:04d}.png",
                               sha256=hashlib.sha256(name.encode()).hexdigest(), fmt="png",
                               width_px=camera.image_size_px[0], height_px=camera.image_size_px[1], size_bytes=1)[1]
        det = Detection(name, True, None, camera.image_size_px, corners_px, ids, "given")
        repo.save_detection(conn, image["id"], repo.board_key(BOARD), det.to_dict())
    return project["id"]


class Recorder(Channel):
    def __init__(self, cancel_after: int | None = None):
        super().__init__()
        self.events, self.cancel_after = [], cancel_after

    def send(self, event):
        self.events.append(event)

    def cancelled(self):
        return self.cancel_after is not None and len(self.events) >= self.cancel_after


# --------------------------------------------------------------------------- the channel and the checks

def test_progress_is_throttled_and_is_where_a_cancel_is_noticed():
    channel = Recorder()
    for k in range(50):
        channel.progress("calibrating", k / 50)        # the same stage, at once: one event
    channel.progress("residuals", 0.5)                 # a new stage: always sent
    assert [e[1] for e in channel.events] == ["calibrating", "residuals"]
    channel.scaled(0.5, 0.5).progress("fit", 0.5)
    assert channel.events[-1] == ("progress", "fit", 0.75)
    channel.cancel_after = 0
    with pytest.raises(Cancelled):
        channel.progress("validation", 0.9)


def test_progress_events_from_a_worker_are_checked():
    assert progress_event(("progress", "calibrating", 0.5)) == ("calibrating", 0.5)
    assert progress_event(("progress", "x", 7.0)) == ("x", 1.0) and progress_event(("progress", "x", -3)) == ("x", 0.0)
    assert progress_event(("progress", "s" * 5_000_000, 0.5)) == ("s" * 120, 0.5)   # a 5 MB stage is cut
    for bad in (("progress", "x", float("nan")), ("progress", "x", float("inf")), ("progress", 3, 0.5),
                ("progress", "x", True), ("progress", "x", "0.5"), ("item", 0, {}), "progress", None):
        assert progress_event(bad) is None, bad


def test_the_store_itself_refuses_nan_progress_and_long_stages(store):
    """The single writer's own guard (job_state.set_progress), whatever its caller checked."""
    with store.connect() as conn:
        analysis = repo.create_analysis(conn, _project_with_detections(conn), {"model": "paper"})
        assert repo.start_analysis(conn, analysis["id"])
        assert job_state.set_progress(conn, "analysis", analysis["id"], "detecting", 0.25)
        assert job_state.set_progress(conn, "analysis", analysis["id"], "x" * 5_000_000, float("nan"))
        row = repo.get_analysis(conn, analysis["id"])
    assert row["progress"] == 0.25 and row["stage"] == "x" * 120


def test_what_a_worker_sends_is_parsed_as_json_and_checked():
    import pickle

    det = detect_image(board_pngs(1)[0], DEMO_BOARD, "a.png")
    assert det["found"] and len(det["corner_cov_px2"]) == len(det["ids"])   # what the detector adds comes through
    assert read_detections(json.dumps([det, None]).encode(), ["a.png", "b.png"]) == [det, None]
    for payload, why in ((pickle.dumps(os.system), "not valid JSON"), (b"[NaN]", "not JSON"),
                         (json.dumps([det]).encode(), "1 detections for 2 images"),
                         (json.dumps([{**det, "corners_px": [[1, "x"]] * len(det["ids"])}, None]).encode(),
                          "not pairs of numbers"),
                         (json.dumps([{**det, "ids": det["ids"][:-1]}, None]).encode(), "do not match"),
                         (json.dumps([{**det, "corner_cov_px2": det["corner_cov_px2"][:-1]}, None]).encode(),
                          "corner covariances do not match"),
                         (json.dumps([{**det, "board_seen": [9, "x"]}, None]).encode(), "not 2 integers")):
        with pytest.raises(BadOutcome, match=why):
            read_detections(payload, ["a.png", "b.png"])
    with pytest.raises(BadOutcome, match="not bytes"):
        read_document({"a": 1})
    with pytest.raises(BadOutcome, match="without its 'sensor_model'"):
        read_analysis_result(b'{"images": []}')


def test_a_result_is_strict_json_with_nan_and_infinity_as_null():
    # oracle: the standard parser in its strictest mode, and the values written by hand
    value = {"a": [1.5, float("nan"), (2, float("inf"))], "b": {"c": -float("inf"), "d": "x"}, "e": np.float64(0.25)}
    assert json.loads(encode(value), parse_constant=pytest.fail) == {"a": [1.5, None, [2, None]],
                                                                     "b": {"c": None, "d": "x"}, "e": 0.25}
    plain = {"corners_px": [[0.1, 2.0]] * 3, "ids": [0, 1, 2], "found": True, "reason": None}
    assert json.loads(encode(plain)) == plain and b" " not in encode(plain)


def board_pngs(n: int) -> list[bytes]:
    """Rendered VGA views of the demo board the detector finds (core.synthetic)."""
    camera = default_camera("paper")
    poses = random_poses(DEMO_BOARD, camera, (0.5, 0.8), n, np.random.default_rng(1))
    return [encode_png(render_board_image(camera, DEMO_BOARD, pose)) for pose in poses]


def test_the_analysis_task_returns_its_result_as_json_and_stops_at_a_cancel(store):
    with store.connect() as conn:
        project_id = _project_with_detections(conn)
        analysis = repo.create_analysis(conn, project_id, {"model": "paper"})
        inputs = repo.analysis_inputs(conn, analysis["id"])
        cached = repo.cached_detections(conn, [i["image_id"] for i in inputs["images"]], repo.board_key(BOARD))
    channel = Recorder()
    result = read_analysis_result(analyse(channel, inputs, cached, analysis["id"], 0.5, {"kind": "local"}))
    assert sum(r["used"] for r in result["images"]) == 6
    assert result["sensor_model"]["provenance"]["inputs"]["executor"] == {"kind": "local"}
    fractions = [e[2] for e in channel.events]
    assert fractions and min(fractions) >= 0.5 and all(e[0] == "progress" for e in channel.events)
    with pytest.raises(Cancelled):
        analyse(Recorder(cancel_after=0), inputs, cached, analysis["id"], 0.0, {"kind": "local"})


# --------------------------------------------------------------------------- the runner: cancel is its own signal

class StubJob(RunningJob):
    """A job that never reports progress and ends only when cancelled."""

    def __init__(self):
        self.cancelled = threading.Event()

    def wait(self, timeout_s):
        return self.cancelled.wait(timeout_s) and False

    def result(self):
        raise AssertionError("a cancelled job's result is never read")

    def progress(self):
        return None

    def cancel(self):
        self.cancelled.set()


class StubExecutor(Executor):
    kind, max_jobs = "stub", 2

    def __init__(self):
        self.jobs: list[StubJob] = []

    def parallelism(self):
        return 1

    def start(self, fn, *args, name="job"):
        self.jobs.append(StubJob())
        return self.jobs[-1]

    def lost_work(self, exc, what):
        return None

    def describe(self):
        return {"kind": "stub", "workers": 1, "scheduler": None, "message": None}


def test_a_cancel_reaches_the_running_task_without_any_progress_write(store):
    executor = StubExecutor()
    runner = JobRunner(store, executor=executor)
    try:
        with store.connect() as conn:
            analysis = repo.create_analysis(conn, _project_with_detections(conn), {"model": "paper"})
        runner.submit(analysis["id"])
        deadline = time.monotonic() + DEADLINE_S
        while not executor.jobs and time.monotonic() < deadline:
            time.sleep(0.01)
        (job,) = executor.jobs
        with store.connect() as conn:
            repo.cancel_analysis(conn, analysis["id"])   # what the API route does, then:
        runner.cancel("analysis", analysis["id"])
        assert job.cancelled.wait(DEADLINE_S)
        with store.connect() as conn:
            row = repo.get_analysis(conn, analysis["id"])
        assert row["state"] == "cancelled" and row["progress"] == 0.0   # no progress was ever written
    finally:
        runner.shutdown()


# --------------------------------------------------------------------------- the watchdog on detections

def test_a_detection_that_never_ends_fails_that_image_only(store, tmp_path):
    """Four images in one task; the third is a FIFO nobody writes (reading it never ends). The two
    before it are kept as the worker handed them over, the third fails with the time limit's reason,
    the fourth is detected by a fresh worker."""
    pngs = iter(board_pngs(3))
    files = []
    for k, name in enumerate(("a.png", "b.png", "hang.png", "c.png")):
        file_name = f"{k:02d}" + hashlib.sha1(name.encode()).hexdigest() + ".png"
        path = store.files.path(file_name)
        path.parent.mkdir(parents=True, exist_ok=True)
        if name == "hang.png":
            os.mkfifo(path)
        else:
            path.write_bytes(next(pngs))
        files.append((k, file_name, name))
    executor = LocalExecutor(1, detect_time_limit_s=3.0)
    try:
        future: Future = executor.detect(store, DEMO_BOARD.to_dict(), files)
        dets = future.result(DEADLINE_S)
        hung_workers = executor._pool("jobs").replaced
    finally:
        executor.shutdown()
    assert [d["name"] for d in dets] == ["a.png", "b.png", "hang.png", "c.png"]
    assert [d["found"] for d in dets] == [True, True, False, True]
    assert dets[2]["reason"].startswith("its detection was stopped after 3 s: decoding or searching this image "
                                        "takes too long; re-encode it")
    assert "CAMSENSOR_DETECT_TIME_LIMIT_S" in dets[2]["reason"]
    assert hung_workers == 1
    for det, (_k, file_name, name) in zip(dets, files):
        if name != "hang.png":   # the oracle: the same file detected in this process
            alone = detect_image(str(store.files.path(file_name)), DEMO_BOARD, name)
            assert det == alone, name
