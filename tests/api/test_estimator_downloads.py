"""The estimator formats through the API: a zip of the estimator's files, the working range as a
query parameter, a refusal with the exporter's reason."""

import io
import zipfile

from api_helpers import project_with_demo_images, wait_for

from camsensor.core.exports.estimator_formats import export_files


def test_estimator_downloads_are_zips_of_the_files_the_core_writes(client, demo):
    project, _made, _ids = project_with_demo_images(client, demo, name="estimators")
    a = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    assert wait_for(client, a["id"])["state"] == "succeeded"
    model = client.get(f"/api/analyses/{a['id']}/model").json()
    for fmt in ("openvins", "kimera", "vins", "basalt"):
        r = client.get(f"/api/analyses/{a['id']}/model", params={"format": fmt, "working_range_m": 1.1, "fps": 25})
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/zip"
        assert r.headers["content-disposition"].endswith(f'-{a["id"]}-{fmt}.zip"')
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:
            got = {n: z.read(n).decode() for n in z.namelist()}
        # oracle: the core's own files for the same model and options (the API adds nothing)
        assert got == export_files(model, fmt, working_range_m=1.1, fps=25)
        assert any("working range 1.1 m" in text for text in got.values())
    bad = client.get(f"/api/analyses/{a['id']}/model", params={"format": "openvins", "working_range_m": -1})
    assert bad.status_code == 422
