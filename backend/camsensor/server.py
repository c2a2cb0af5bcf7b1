"""Running the service: `serve(...)` (what `camsensor serve` calls) and the first-start demo."""

from __future__ import annotations

import logging
import re
import sys
import threading

from .jobs import JobRunner
from .settings import Settings
from .store import Store, repo
from .store.db import utc_now
from .store.image_format import SNIFF_BYTES
from .store.ingest import UploadLimits, ingest
from .store.lock import DataDirLock

log = logging.getLogger("camsensor.server")

DEMO_PROJECT = "Demo: paper-like camera"
DEMO_NOTES = ("Created on first start from camsensor's synthetic generator: the paper's camera (pinhole + k1), "
              "a 9x6 chessboard with 20 mm squares, three range bands, and pixel noise that shrinks with range "
              "(sigma = 0.76 - 0.45 * range_m px). Delete it any time; CAMSENSOR_DEMO=off skips it.")
DEMO_SEEDED_KEY = "demo_seeded_utc"
DEMO_IMAGES_PER_SESSION = 12
DEMO_SEED = 0


def serve(host: str | None = None, port: int | None = None, data_dir: str | None = None, **overrides) -> None:
    """Start uvicorn with create_app; arguments that are None fall back to CAMSENSOR_* / defaults."""
    import uvicorn

    from .app import create_app

    try:
        settings = Settings.from_env(host=host, port=port, data_dir=data_dir, **overrides)
        app = create_app(settings)
        probe = DataDirLock(settings.data_dir)   # fail here with one line, not in uvicorn's startup
        probe.acquire()
        probe.release()
    except (ValueError, RuntimeError) as exc:   # bad setting, unusable data dir: say so, don't crash-loop noisily
        print(f"camsensor serve: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    app.state.runner.warm_up()
    print(f"camsensor {settings.data_dir.resolve()} -> http://{settings.host}:{settings.port}/", file=sys.stderr)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=settings.log_level)
    logging.getLogger("uvicorn.access").addFilter(RedactToken())   # after Config has set up logging
    uvicorn.Server(config).run()


class RedactToken(logging.Filter):
    """Keep the API token out of the access log: `?access_token=...` (image and download URLs) -> `***`."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(_TOKEN_IN_URL.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        return True


_TOKEN_IN_URL = re.compile(r"((?:^|[?&])access_token=)[^&\s]*")


def start_demo_seeding(store: Store, runner: JobRunner, settings: Settings | None = None,
                       images_per_session: int = DEMO_IMAGES_PER_SESSION) -> threading.Thread | None:
    """On a fresh data dir only (never again, even if the user deletes the demo), seed the demo
    project in a background thread so startup stays fast; the analysis then shows its progress."""
    with store.connect() as conn:
        if repo.get_meta(conn, DEMO_SEEDED_KEY) is not None or repo.list_projects(conn):
            return None
        repo.set_meta(conn, DEMO_SEEDED_KEY, utc_now())
    thread = threading.Thread(target=_seed_demo_logged, name="demo-seed", daemon=True,
                              args=(store, runner, settings or Settings(), images_per_session))
    thread.start()
    return thread


def _seed_demo_logged(*args) -> None:
    try:
        seed_demo(*args)
    except Exception:
        log.exception("could not create the demo project")


def seed_demo(store: Store, runner: JobRunner, settings: Settings,
              images_per_session: int = DEMO_IMAGES_PER_SESSION) -> int:
    """Create the demo project through the same store functions as uploads; returns the analysis id."""
    import numpy as np

    from .api.schemas import AnalysisCreate
    from .core.synthetic import demo_sessions

    limits = UploadLimits.from_settings(settings)
    with store.connect() as conn:
        project = repo.create_project(conn, DEMO_PROJECT, DEMO_NOTES)
    sessions, truth = demo_sessions(np.random.default_rng(DEMO_SEED), n_per_session=images_per_session)
    with store.connect() as conn:
        for s in sessions:
            session = repo.create_session(conn, project["id"], s["label"], list(s["range_cm"]), truth.board)
            for name, data in s["images"]:
                temp = store.files.new_temp()
                temp.limit_bytes = limits.for_head(data[:SNIFF_BYTES])
                temp.write(data)
                ingest(conn, store.files, session["id"], temp, name, limits)
        analysis = repo.create_analysis(conn, project["id"], AnalysisCreate(model="paper").options())
    runner.submit(analysis["id"])
    log.info("demo project %s created; analysis %s queued", project["id"], analysis["id"])
    return analysis["id"]
