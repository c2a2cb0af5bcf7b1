"""What the HTML of a direct link to a finished analysis (/analyses/{id}) carries besides the page.

The data the page's first screen is built from (the analysis, its project, the result, the known
truth, the export formats) comes inside the HTML as one JSON script (api.js answers the page's
first requests for those URLs from it), so the first figure is drawn as soon as the app's
modules have run, with no request to wait for; the larger views (residuals, range plot, first
group) are preloaded, so the browser asks for them while plotly.js and the modules load. On a
cold link on a busy 2-core machine the first screen's five requests took seconds, queued on the
browser's six connections ahead of the modules.

Nothing is inlined or preloaded for any other page, an analysis without a result, or a server with
an API token (the HTML is served without one; a preload cannot send it)."""

from __future__ import annotations

import gzip
import json
import logging
import sqlite3

from ..store import Store, repo
from . import result_cache, result_slices
from .bodies import Analysis, Project
from .result_routes import export_support_view, truth_body

log = logging.getLogger("camsensor")

# Where index.html takes them.
MARK = "<!-- result preloads -->"
# The id of the JSON script (frontend/js/api.js reads it).
SCRIPT_ID = "page-data"
# Fetched by the page alongside the first screen (frontend/js/views/analysis.js).
PRELOADED_VIEWS = ("/residuals", "/range-plot", "/groups/0")


def _json(value) -> str:
    return result_cache.dumps(value)


def _first_screen(conn, store: Store, analysis: dict) -> dict[str, str]:
    """{URL: its JSON body as the API sends it} for the first screen's requests."""
    base = f"/api/analyses/{analysis['id']}"
    db, analysis_id = store.db_path, analysis["id"]
    views = {
        base: lambda: _json(Analysis.model_validate(analysis).model_dump(mode="json")),
        f"/api/projects/{analysis['project_id']}": lambda: _json(
            Project.model_validate(repo.get_project(conn, analysis["project_id"])).model_dump(mode="json")),
        base + "/result": lambda: gzip.decompress(result_cache.encoded(conn, db, analysis_id, "summary", result_slices.summary)).decode(),
        base + "/truth": lambda: _json(truth_body(conn, store, analysis_id)),
        base + "/export-support": lambda: gzip.decompress(
            result_cache.encoded(conn, db, analysis_id, "export support", export_support_view)).decode(),
    }
    out = {}
    for url, make in views.items():
        try:
            out[url] = make()
        except Exception as exc:   # noqa: BLE001 - the page must load: that view's own request shows its error
            log.debug("page data: %s left to its request (%s)", url, exc)
    return out


def page_extras(store: Store, analysis_id: int) -> str:
    """The JSON script and preload links for /analyses/{analysis_id}; "" unless it has a result."""
    try:
        with store.connect() as conn:
            analysis = repo.get_analysis(conn, analysis_id)
            if analysis["state"] != "succeeded":
                return ""
            inline = _first_screen(conn, store, analysis)
    except (repo.NotFound, sqlite3.Error):   # no such analysis, or the store cannot answer: the page asks itself
        return ""
    base = f"/api/analyses/{analysis_id}"
    # "<" only occurs inside JSON strings, where \u003c is the same character: no "</script>" ends it early
    body = "{" + ",".join(f"{json.dumps(url)}:{text}" for url, text in inline.items()).replace("<", "\\u003c") + "}"
    script = f'<script type="application/json" id="{SCRIPT_ID}">{body}</script>'
    hrefs = [base + view for view in PRELOADED_VIEWS]
    return script + "".join(f'<link rel="preload" as="fetch" crossorigin="anonymous" href="{h}">' for h in hrefs)
