"""The demo project a fresh data dir starts with: rendered range sessions with a known sigma(range).

The images are rendered in a worker process (rendering needs OpenCV, which the web process never
loads), then stored through the same functions as uploads, and analysed like any project.
"""

from __future__ import annotations

import base64
import logging
import threading

from ..core.board import BoardSpec
from ..core.options import AnalysisOptions
from ..settings import Settings
from ..store import Store, organize, repo
from ..store.db import utc_now
from ..core.image_probe import SNIFF_BYTES
from ..store.ingest import UploadLimits, ingest
from .jobs import JobRunner
from .jobs.demo_task import demo_truth_task, render_demo_task
from .jobs.outcome import read_document

log = logging.getLogger("camsensor.demo")

DEMO_PROJECT = "Demo: paper-like camera"
DEMO_NOTES = ("Created on first start from camsensor's synthetic generator: the paper's camera (pinhole + k1), "
              "a 9x6 chessboard with 20 mm squares, three range bands, and pixel noise that shrinks with range "
              "(sigma = 0.76 - 0.45 r px, r the range in m). Delete it any time; CAMSENSOR_DEMO=off skips it.")
DEMO_SEEDED_KEY = "demo_seeded_utc"
DEMO_IMAGES_PER_SESSION = 12
DEMO_SEED = 0


def start_demo_seeding(store: Store, runner: JobRunner, settings: Settings | None = None,
                       images_per_session: int = DEMO_IMAGES_PER_SESSION) -> threading.Thread | None:
    """On a fresh data dir only (never again, even if the user deletes the demo), seed the demo
    project in a background thread so startup stays fast; the analysis then shows its progress."""
    with store.connect() as conn:
        if repo.get_meta(conn, DEMO_SEEDED_KEY) is not None or repo.list_projects(conn):
            return None
    thread = threading.Thread(target=_seed_demo_logged, name="demo-seed", daemon=True,
                              args=(store, runner, settings or Settings(), images_per_session))
    thread.start()
    return thread


def _seed_demo_logged(store: Store, runner: JobRunner, *args) -> None:
    try:
        seed_demo(store, runner, *args)
    except Exception:
        if runner.stopping:   # stopped while rendering: the next start seeds it
            log.warning("the server stopped before the demo project was created; the next start creates it")
        else:
            log.exception("could not create the demo project")


def seed_demo(store: Store, runner: JobRunner, settings: Settings,
              images_per_session: int = DEMO_IMAGES_PER_SESSION) -> int:
    """Create the demo project through the same store functions as uploads; returns the analysis id."""
    limits = UploadLimits.from_settings(settings)
    rendered = read_document(runner.call(render_demo_task, images_per_session, DEMO_SEED), "demo")   # OpenCV stays there
    sessions, board = rendered["sessions"], rendered["board"]
    truth = read_document(runner.call(demo_truth_task), "demo truth")
    with store.connect() as conn:
        project = repo.create_project(conn, DEMO_PROJECT, DEMO_NOTES)
        repo.set_meta(conn, DEMO_SEEDED_KEY, utc_now())   # never again, even if the user deletes it
        organize.set_project_truth(conn, project["id"], truth)   # the dashboard draws it on sigma(range)
        for s in sessions:
            session = repo.create_session(conn, project["id"], s["label"], list(s["range_cm"]),
                                          BoardSpec.from_dict(board))
            for name, png_base64 in s["images"]:
                data = base64.b64decode(png_base64)
                temp = store.files.new_temp()
                temp.limit_bytes = limits.for_head(data[:SNIFF_BYTES])
                temp.write(data)
                ingest(conn, store.files, session["id"], temp, name, limits)
        options = {k: v for k, v in AnalysisOptions(model="paper").to_dict().items() if k != "exclude"}
        analysis = repo.create_analysis(conn, project["id"], options)
    runner.submit(analysis["id"])
    log.info("demo project %s created; analysis %s queued", project["id"], analysis["id"])
    return analysis["id"]
