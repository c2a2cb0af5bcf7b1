"""GET /api/compare: two analyses of one project, paired over the photos they share.

Oracles: identities of the paired bootstrap (an analysis compared with itself differs by
exactly 0 with sd 0) and the counts of shared photos, which the test sets up."""

from __future__ import annotations

from api_helpers import project_with_demo_images, wait_for


def _analyse(client, project_id, **options) -> int:
    r = client.post(f"/api/projects/{project_id}/analyses", json={"model": "paper", "validation_folds": 0, **options})
    assert r.status_code == 202, r.text
    done = wait_for(client, r.json()["id"])
    assert done["state"] == "succeeded", done
    return done["id"]


def test_compare_pairs_the_shared_photos(client, demo):
    project, _sessions, ids = project_with_demo_images(client, demo)
    first = _analyse(client, project["id"])
    dropped = sorted(ids)[0]
    r = client.patch(f"/api/images/{ids[dropped]}", json={"excluded": True})
    assert r.status_code == 200, r.text
    second = _analyse(client, project["id"])

    same = client.get(f"/api/compare?a={first}&b={first}").json()
    assert same["n_shared"] == len(ids) and same["n_only_a"] == same["n_only_b"] == 0
    for g in same["groups"]:
        assert g["sigma_px"]["delta"] == 0.0 and g["sigma_px"]["sd_delta"] == 0.0

    c = client.get(f"/api/compare?a={first}&b={second}").json()
    assert (c["n_shared"], c["n_only_a"], c["n_only_b"]) == (len(ids) - 1, 1, 0)
    assert dropped not in c["shared_images"]
    assert "paired" in c["method"]
    tags = {g["label"] for g in c["groups"] if g["source"] == "tag"}
    assert tags == {s["label"] for s in demo[0]}
    for g in c["groups"]:
        d = g["sigma_px"]
        assert d["ci95_delta"][0] <= d["delta"] <= d["ci95_delta"][1]


def test_compare_answers_in_words_for_bad_ids(client):
    assert client.get("/api/compare?a=1&b=2").status_code == 404
    r = client.get("/api/compare?a=x&b=2")
    assert r.status_code == 422 and r.json()["detail"].startswith("a: ") and "integer" in r.json()["detail"]


def test_the_schema_route_serves_what_camsensor_schema_prints(client):
    """Oracle: the CLI's `camsensor schema` output, an independent path to the same schema."""
    import json
    import subprocess
    import sys

    r = client.get("/api/schema/sensor-model")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/schema+json")
    printed = subprocess.run([sys.executable, "-m", "camsensor.cli", "schema"], capture_output=True, text=True, check=True)
    assert r.json() == json.loads(printed.stdout)
    assert r.json()["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_compare_pairs_photos_by_content_not_by_name_and_runs_in_a_worker(client, demo, monkeypatch):
    """Oracles: the same photos under other names analysed alike give delta 0 with sd 0 (paired, an
    identity); other photos under the same names share nothing. The comparison runs in a worker:
    this process' compare_analyses is made to fail, and the answers do not change."""
    import numpy as np

    import camsensor.core.compare
    from camsensor.core.synthetic import demo_sessions

    sessions, truth = demo
    a = _analyse(client, project_with_demo_images(client, demo, "original")[0]["id"])
    renamed = ([{**s, "images": [(f"renamed-{n}", d) for n, d in s["images"]]} for s in sessions], truth)
    b = _analyse(client, project_with_demo_images(client, renamed, "renamed")[0]["id"])
    others, _ = demo_sessions(np.random.default_rng(99), n_per_session=4)
    same_names = ([{**s, "images": [(n, d) for (n, _), (_, d) in zip(mine["images"], s["images"])]}
                   for mine, s in zip(sessions, others)], truth)
    c = _analyse(client, project_with_demo_images(client, same_names, "other photos")[0]["id"])

    def not_here(*_args, **_kw):
        raise AssertionError("the comparison ran in the web process")

    monkeypatch.setattr(camsensor.core.compare, "compare_analyses", not_here)
    paired = client.get(f"/api/compare?a={a}&b={b}").json()
    assert (paired["n_shared"], paired["n_only_a"], paired["n_only_b"]) == (12, 0, 0)
    assert paired["pairing"] == "photo content (sha256)"
    assert paired["groups"] and all(g["sigma_px"]["delta"] == 0.0 and g["sigma_px"]["sd_delta"] == 0.0
                                    for g in paired["groups"])
    apart = client.get(f"/api/compare?a={a}&b={c}").json()
    assert (apart["n_shared"], apart["n_only_a"], apart["n_only_b"]) == (0, 12, 12)
    assert all(g["sigma_px"]["sd_delta"] > 0 for g in apart["groups"])
