"""Property-based fuzzing of the corners-file reader and the multipart reader (bench/fuzz_props.py),
bounded for CI: MAX_EXAMPLES per property, derandomized (the same cases every run, so a failure
is reproducible). The long, randomized run: `python bench/fuzz_long.py --minutes 10`.
Plus the upload route on fuzzed bodies through the app: never a 5xx, never a temp file left."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

import fuzz_props   # bench/fuzz_props.py
import hstate

MAX_EXAMPLES = 150
CI = settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))


@pytest.mark.parametrize("name", sorted(fuzz_props.PROPERTIES))
def test_parser_property(name):
    strategies, check = fuzz_props.PROPERTIES[name]
    CI(given(*strategies)(check))()


# Found by these properties: a whole number beyond 64 bits in "ids", or beyond float range in
# "corners_px", raised OverflowError (a traceback from `camsensor analyze --corners`, not exit 2).
@pytest.mark.parametrize("where, value, words", [
    ("ids", 2 ** 70, "out of range"), ("corners_px", [10 ** 400, 1], "beyond float range"),
    pytest.param("image_size_px", [10 ** 30, 480], None, id="size"),
])
def test_corners_reader_known_cases(where, value, words):
    doc = fuzz_props._valid_doc(1, with_ids=True)
    if where == "ids":
        doc["images"][0]["ids"][0] = value
    elif where == "corners_px":
        doc["images"][0]["corners_px"][0] = value
    else:
        doc["image_size_px"] = value
    fuzz_props.check_corners_reader(doc)   # only ValueError, with a message
    if words:
        from camsensor.core.corners_file import detections_from_corners_json

        with pytest.raises(ValueError, match=words):
            detections_from_corners_json(doc)


def test_corners_file_board_with_an_unknown_key_is_refused():
    """As in the API: a typo in the board ("colls") names the key instead of being dropped."""
    from camsensor.core.corners_file import detections_from_corners_json

    doc = fuzz_props._valid_doc(1, with_ids=True)
    doc["board"]["colls"] = 9
    with pytest.raises(ValueError, match="board: unknown key 'colls'; a board has type, cols, rows"):
        detections_from_corners_json(doc)


@settings(CI, max_examples=40)
@given(fuzz_props.garbage_multipart())
def test_upload_route_on_fuzzed_bodies_is_never_a_server_error(client, world, ct_body):
    content_type, body = ct_body
    r = client.post(f"/api/sessions/{world['session']['id']}/images", content=body,
                    headers={"content-type": content_type})
    assert r.status_code in (200, 413, 422), (r.status_code, r.text[:300])
    assert hstate.temp_files(client.app.state.settings.data_dir) == []
