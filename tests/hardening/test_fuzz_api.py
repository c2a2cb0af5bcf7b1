"""API fuzzing: schemathesis generates requests from the service's own OpenAPI schema.

Every operation gets a bounded, derandomized run (MAX_EXAMPLES each, ~30 s in all) against
the real app on a data dir seeded with a project, a session, images and a succeeded
analysis; half the generated ids are replaced by those real ids, so the fuzzer reaches
existing resources and not only 404s. Checks: no 5xx, every status code, content type,
header and body is the documented one (schemathesis' default checks).

Excluded, on purpose: `positive_data_acceptance` (ST202), which expects every request that
fits the JSON Schema to succeed. The API validates more than JSON Schema can say (lo < hi,
increasing bin edges, a plausible board, non-blank names), and answers those with a
documented 422 and its reason, which the schema-conformance checks do verify.
"""

from __future__ import annotations

import itertools

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import positive_data_acceptance

import corpus
import hstate
from camsensor.api.app import create_app
from camsensor.settings import Settings

MAX_EXAMPLES = 10


@pytest.fixture(scope="module")
def seeded(tmp_path_factory):
    settings_ = Settings(data_dir=tmp_path_factory.mktemp("fuzz") / "data", demo=False, workers=1,
                         detect_on_upload=False)
    app = create_app(settings_)
    # lifespan: lock, recovery, and the job runner's shutdown at the end
    with TestClient(app, base_url="http://127.0.0.1") as client:
        project = client.post("/api/projects", json={"name": "Fuzzed"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "60-90cm", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
        answer = client.post(f"/api/sessions/{session['id']}/images",
                             files=[("files", (f"v{i}.png", d)) for i, d in enumerate(corpus.good_views())]).json()
        analysis = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
        done = hstate.wait_for(lambda i: client.get(f"/api/analyses/{i}").json(), analysis["id"])
        assert done["state"] == "succeeded", done
        ids = {"project_id": project["id"], "session_id": session["id"],
               "image_id": answer["results"][0]["image_id"], "analysis_id": analysis["id"], "index": 0}
        yield app, ids
        assert client.get("/api/health").json()["status"] == "ok"


@pytest.fixture(scope="module")
def fuzz_schema(seeded):
    app, _ids = seeded

    async def without_lifespan(scope, receive, send):
        """schemathesis runs the lifespan around every call; the app's already runs (see `seeded`)."""
        if scope["type"] == "lifespan":
            while (await receive())["type"] != "lifespan.shutdown":
                await send({"type": "lifespan.startup.complete"})
            await send({"type": "lifespan.shutdown.complete"})
            return
        # schemathesis' ASGI client sends Host: testserver, a name the server does not answer to
        headers = [(k, b"127.0.0.1") if k == b"host" else (k, v) for k, v in scope.get("headers", [])]
        await app({**scope, "headers": headers}, receive, send)

    return schemathesis.openapi.from_asgi("/openapi.json", without_lifespan)


schema = schemathesis.pytest.from_fixture("fuzz_schema")
_counter = itertools.count()


@schema.parametrize()
@settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case, seeded):
    _app, ids = seeded
    # Every other case: point integer ids at real resources (DELETE keeps random ids so the seed survives).
    if case.method.upper() != "DELETE" and case.path_parameters and next(_counter) % 2 == 0:
        for name, value in list(case.path_parameters.items()):
            if name in ids and isinstance(value, int) and not isinstance(value, bool):
                case.path_parameters[name] = ids[name]
    case.call_and_validate(excluded_checks=[positive_data_acceptance])
