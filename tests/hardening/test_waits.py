"""No unbounded wait on the request path, and no worker held forever (corpus cases decode_never_ends,
preview_never_renders, previews_flood): a render or a detection that never ends is stopped by the
watchdog at its time limit, fails only its image with the reason, and the server answers meanwhile;
previews beyond the preview pool's queue get a 503 with Retry-After.

The hostile input is a FIFO nobody writes in place of a stored image: reading it never ends, which
is what a decode bomb (a CPU-bound progressive JPEG) looks like to the watchdog, without a
machine-dependent running time. Oracles: the answers' status codes and messages, their order of
completion (the health check ends while the render still hangs), and the pool's own count of
replaced workers. No assertion is timed: every wait is a deadline."""

from __future__ import annotations

import asyncio
import os

import httpx
import pytest

import corpus
import hstate


def fifo_in_place_of(data_dir, image_id: int) -> None:
    row = next(r for r in hstate.stored_images(data_dir) if r["id"] == image_id)
    path = data_dir / "images" / row["file_name"][:2] / row["file_name"]
    path.unlink()
    os.mkfifo(path)


def asgi(client):
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=client.app), base_url="http://127.0.0.1", timeout=120)


def new_world(client, n: int = 3) -> tuple[int, list[int]]:
    project = client.post("/api/projects", json={"name": "p"}).json()
    session = client.post(f"/api/projects/{project['id']}/sessions",
                          json={"label": "near", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
    answer = client.post(f"/api/sessions/{session['id']}/images",
                         files=[("files", (f"v{i}.png", data)) for i, data in enumerate(corpus.good_views()[:n])]).json()
    return project["id"], [r["image_id"] for r in answer["results"]]


def test_a_preview_that_never_renders_is_a_422_at_its_limit_and_the_server_answers_meanwhile(make_client, data_dir):
    with make_client(workers=1, preview_time_limit_s=2) as client:
        _project_id, ids = new_world(client)
        fifo_in_place_of(data_dir, ids[0])
        done = []

        async def scenario():
            async with asgi(client) as http:
                async def preview():
                    r = await http.get(f"/api/images/{ids[0]}/preview?size=320")
                    done.append("preview")
                    return r

                async def meanwhile():
                    await asyncio.sleep(0.3)   # the render has started (and hangs)
                    answers = [await http.get("/api/health"), await http.get("/api/projects")]
                    done.append("health")
                    return answers

                return await asyncio.gather(preview(), meanwhile())

        hung, (health, projects) = asyncio.run(scenario())
        assert done == ["health", "preview"]   # the server answered while the render hung
        assert health.json()["status"] == "ok" and projects.status_code == 200
        assert hung.status_code == 422
        assert hung.json()["detail"] == (f"image {ids[0]} cannot be shown: rendering it took longer than 2 s "
                                         "(CAMSENSOR_PREVIEW_TIME_LIMIT_S); re-encode it (e.g. as PNG or a baseline "
                                         "JPEG) or reduce it")
        previews = client.app.state.previews
        renders = previews.renders
        again = client.get(f"/api/images/{ids[0]}/preview?size=320")   # remembered: no worker held again
        assert again.status_code == 422 and again.json() == hung.json() and previews.renders == renders
        fine = client.get(f"/api/images/{ids[1]}/preview?size=320")    # the replaced worker renders the others
        assert fine.status_code == 200 and fine.content[:3] == b"\xff\xd8\xff"
        assert client.app.state.runner.executor._pool("interactive").replaced == 1


def test_previews_beyond_the_preview_queue_get_a_503_with_retry_after(make_client, data_dir):
    with make_client(workers=1, preview_time_limit_s=3, preview_queue=1) as client:
        _project_id, ids = new_world(client)
        fifo_in_place_of(data_dir, ids[0])

        async def flood():
            async with asgi(client) as http:
                return await asyncio.gather(*[http.get(f"/api/images/{ids[0]}/preview?size={size}")
                                              for size in (160, 320, 640)])

        answers = asyncio.run(flood())
        codes = sorted(r.status_code for r in answers)
        # one render runs, one waits (the queue holds one), the third finds the queue full; which of them
        # waits depends on how soon the first reached the worker: one or two 503s
        assert set(codes) == {422, 503} and 1 <= codes.count(503) <= 2, codes
        for r in answers:
            if r.status_code == 503:
                assert r.headers["retry-after"] == "2"
                assert r.json()["detail"].startswith("too many previews are being rendered (the preview pool has 1 "
                                                     "tasks waiting, its limit); retry shortly")
        assert client.get("/api/health").json()["status"] == "ok"


def test_a_detection_that_never_ends_fails_that_image_and_the_analysis_goes_on(make_client, data_dir):
    with make_client(workers=1, detect_time_limit_s=3, detect_on_upload=False) as client:
        project_id, ids = new_world(client, n=5)
        fifo_in_place_of(data_dir, ids[2])
        r = client.post(f"/api/projects/{project_id}/analyses", json={"model": "paper", "validation_folds": 0})
        assert r.status_code == 202, r.text
        status = hstate.wait_for(lambda i: client.get(f"/api/analyses/{i}").json(), r.json()["id"])
        assert status["state"] == "succeeded", status
        image = client.get(f"/api/images/{ids[2]}").json()
        assert image["detection"]["status"] == "not_found"
        assert image["detection"]["reason"] == (
            "its detection was stopped after 3 s: decoding or searching this image takes too long; re-encode it "
            "(e.g. as PNG or a baseline JPEG) or reduce it; the limit is CAMSENSOR_DETECT_TIME_LIMIT_S")
        rows = {row["name"]: row for row in client.get(f"/api/analyses/{status['id']}/result").json()["images"]}
        assert rows["v2.png"]["used"] is False and sum(row["used"] for row in rows.values()) == 4
        assert client.app.state.runner.executor._pool("jobs").replaced == 1


@pytest.mark.parametrize("setting", ["detect_time_limit_s", "preview_time_limit_s", "preview_queue",
                                     "preview_workers"])
def test_the_limits_are_settings_with_their_names(setting):
    from camsensor.settings import Settings

    with pytest.raises(ValueError, match=f"CAMSENSOR_{setting.upper()} must be"):
        Settings(**{setting: 0})
