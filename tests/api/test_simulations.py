"""SLAM simulations through the real app: start, poll, result; visual on a finished analysis'
fitted model; refused requests with their messages; cancel; a failed run; restart -> interrupted.
Runs are short (2 seeds, 300 steps, 20 particles) so the tests stay quick on 2 shared cores."""

from __future__ import annotations

from api_helpers import project_with_demo_images, wait_for
from camsensor.store import Store, repo, simulations

SHORT = {"seeds": 2, "steps": 300}
INTERRUPTED = "the server stopped while this simulation was running; start it again"
METRIC_KEYS = {"path_error_accum_m", "path_error_rms_m", "landmark_error_rms_m", "nees", "nees_in_95_fraction",
               "diverged_fraction"}


def wait_sim(client, simulation_id) -> dict:
    return wait_for(client, simulation_id, "simulations")


def start(client, body) -> dict:
    r = client.post("/api/simulations", json=body)
    assert r.status_code == 202, r.text
    return r.json()


def check_result(result, settings, seeds=2, steps=300):
    assert list(result["settings"]) == settings
    for name in settings:
        metrics = result["settings"][name]["metrics"]
        assert METRIC_KEYS <= set(metrics)
        for key in METRIC_KEYS:
            assert {"mean", "ci95", "n"} <= set(metrics[key]) and metrics[key]["n"] == seeds
            assert "sd" in metrics[key] or key == "diverged_fraction"   # a Wilson interval has no sd
    ref = settings[0]
    assert set(result["paired_differences"]) == {f"{n}_minus_{ref}" for n in settings[1:]}
    assert result["seeds"] == list(range(seeds)) and result["config"]["n_steps_run"] == steps
    assert set(result["timeseries"]["settings"]) == set(settings)
    assert set(result["trajectories"]["settings"]) == set(settings)


def test_paper_table2_start_progress_result(client):
    sim = start(client, {"experiment": "paper-table2", **SHORT, "particles": 20})
    assert sim["state"] == "queued" and sim["experiment"] == "paper-table2"
    assert (sim["seeds"], sim["steps"], sim["particles"], sim["association"]) == (2, 300, 20, None)
    done = wait_sim(client, sim["id"])
    assert done["state"] == "succeeded", done
    assert done["progress"] == 1 and done["started_utc"] and done["finished_utc"]
    assert done["message"].startswith("2 seeds x 300 steps; accumulated path error accurate ")

    r = client.get(f"/api/simulations/{sim['id']}/result")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    result = r.json()
    check_result(result, ["accurate", "under", "over"])
    assert result["experiment"] == "paper-table2" and result["config"]["filter"]["n_particles"] == 20

    second = start(client, {"experiment": "paper-table2", "seeds": 1, "steps": 50, "particles": 5,
                            "association": "unknown"})
    listed = client.get("/api/simulations").json()
    assert [s["id"] for s in listed] == [second["id"], sim["id"]]   # newest first
    assert wait_sim(client, second["id"])["state"] == "succeeded"


def test_default_steps_is_the_papers_run(client):
    sim = start(client, {"experiment": "paper-table2", "seeds": 1})
    assert sim["steps"] == 8225
    client.post(f"/api/simulations/{sim['id']}/cancel")   # not needed for the test: don't spend minutes on it


def test_visual_on_a_finished_analysis_model(client, demo):
    project, _sessions, _ids = project_with_demo_images(client, demo)
    analysis = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    assert wait_for(client, analysis["id"])["state"] == "succeeded"
    fitted = client.get(f"/api/analyses/{analysis['id']}/result").json()["sensor_model"]

    sim = start(client, {"experiment": "visual", **SHORT, "analysis_id": analysis["id"]})
    assert sim["analysis_id"] == analysis["id"] and sim["model_source"] == f"analysis {analysis['id']} (Lab camera)"
    done = wait_sim(client, sim["id"])
    assert done["state"] == "succeeded", done
    result = client.get(f"/api/simulations/{sim['id']}/result").json()
    check_result(result, ["range_aware", "constant_mean", "under", "over"])
    used = result["config"]["sensor_model"]
    assert used["source"] == "sensor-model"
    assert used["fx"] == fitted["camera"]["fx"] and used["valid_range_m"] == fitted["range_model"]["valid_range_m"]

    builtin = start(client, {"experiment": "visual", "seeds": 1, "steps": 100, "builtin_model": "increasing"})
    assert builtin["model_source"] == "built-in increasing"
    assert wait_sim(client, builtin["id"])["state"] == "succeeded"


def test_refused_requests_say_why_and_create_nothing(client):
    with client.app.state.store.connect() as conn:   # an analysis that has not run (yet)
        project = repo.create_project(conn, "Empty")
        queued_id = conn.execute(
            "INSERT INTO analyses (project_id, state, options_json, inputs_json, created_utc) "
            "VALUES (?, 'queued', '{}', '{\"images\": []}', 'now')", (project["id"],)).lastrowid
    cases = [
        ({"experiment": "slam"}, 422, "experiment: must be 'paper-table2' or 'visual' (got 'slam')"),
        ({}, 422, "experiment: is required"),
        ({"experiment": "visual", "seeds": 0}, 422,
         "seeds: must be between 1 and 50 (got 0); a few seeds give a quick look, 20 or more firm intervals"),
        ({"experiment": "paper-table2", "seeds": 1000}, 422,
         "seeds: must be between 1 and 50 (got 1000); a few seeds give a quick look, 20 or more firm intervals"),
        ({"experiment": "paper-table2", "steps": 0}, 422,
         "steps: must be between 1 and 20000 (got 0); the paper's run is 8225"),
        ({"experiment": "paper-table2", "seeds": True}, 422, "seeds: must be a whole number"),
        ({"experiment": "paper-table2", "association": "guess"}, 422,
         "association: must be 'known' or 'unknown' (got 'guess')"),
        ({"experiment": "paper-table2", "analysis_id": 1}, 422,
         "analysis_id and builtin_model apply to experiment 'visual' only"),
        ({"experiment": "visual", "particles": 50}, 422,
         "particles and association apply to experiment 'paper-table2' only (visual runs EKF-SLAM with known association)"),
        ({"experiment": "visual", "builtin_model": "flat"}, 422,
         "builtin_model: must be 'paper-bands' or 'increasing' (got 'flat')"),
        ({"experiment": "visual", "analysis_id": 1, "builtin_model": "increasing"}, 422,
         "give analysis_id or builtin_model, not both"),
        ({"experiment": "visual", "analysis_id": 999}, 422, "analysis_id: analysis 999 not found"),
        ({"experiment": "visual", "analysis_id": queued_id}, 409,
         f"analysis_id: analysis {queued_id} has no result: it is queued; choose a succeeded analysis"),
        ({"experiment": "visual", "speed": 3}, 422, "speed: is not a known field"),
    ]
    for body, status, detail in cases:
        r = client.post("/api/simulations", json=body)
        assert (r.status_code, r.json()) == (status, {"detail": detail}), body
    assert client.get("/api/simulations").json() == []
    assert client.get("/api/simulations/7").json() == {"detail": "simulation 7 not found"}
    assert client.get("/api/simulations/7/result").status_code == 404
    assert client.post("/api/simulations/7/cancel").status_code == 404


def test_cancel_and_a_failed_run(client):
    sim = start(client, {"experiment": "paper-table2", "seeds": 3, "steps": 4000})
    r = client.post(f"/api/simulations/{sim['id']}/cancel")
    assert r.status_code == 200 and r.json()["state"] == "cancelled" and r.json()["message"] == "cancelled by the user"
    assert client.post(f"/api/simulations/{sim['id']}/cancel").json() == {
        "detail": f"simulation {sim['id']} has already ended (cancelled); nothing to cancel"}
    assert wait_sim(client, sim["id"])["state"] == "cancelled"
    assert client.get(f"/api/simulations/{sim['id']}/result").json() == {
        "detail": f"simulation {sim['id']} has no result: it was cancelled"}

    # A run the experiment refuses (a config the API would never build) ends `failed` with the reason.
    with client.app.state.store.connect() as conn:
        bad = simulations.create_simulation(conn, "paper-table2", {"seeds": 1, "steps": 10},
                                            {"n_steps": 10, "wheel_count": 3}, [0])
    client.app.state.runner.submit_simulation(bad["id"])
    failed = wait_sim(client, bad["id"])
    assert failed["state"] == "failed" and failed["message"] == "unknown config key(s) for paper-table2: wheel_count"
    assert client.get(f"/api/simulations/{bad['id']}/result").json() == {
        "detail": f"simulation {bad['id']} has no result: it failed: "
                  "unknown config key(s) for paper-table2: wheel_count"}


def test_restart_marks_a_running_simulation_interrupted(make_client, data_dir):
    with make_client():
        pass   # a server created the data dir, then stopped
    store = Store(data_dir)   # a job that was running when that server died (SIGKILL: no shutdown hook ran)
    with store.connect() as conn:
        sim = simulations.create_simulation(conn, "paper-table2", {"seeds": 2, "steps": 300}, {"n_steps": 300}, [0, 1])
        assert simulations.start_simulation(conn, sim["id"])
        simulations.set_progress(conn, sim["id"], "seed 1/2 under (fastslam2) 20%", 0.2)
        assert simulations.get_simulation(conn, sim["id"])["state"] == "running"

    with make_client() as client:   # the next server on the same data dir
        status = client.get(f"/api/simulations/{sim['id']}").json()
        assert status["state"] == "interrupted" and status["message"] == INTERRUPTED and status["finished_utc"]
        assert status["stage"] == "seed 1/2 under (fastslam2) 20%" and status["progress"] == 0.2
        assert client.get(f"/api/simulations/{sim['id']}/result").json() == {
            "detail": f"simulation {sim['id']} has no result: it was interrupted: {INTERRUPTED}"}
        again = start(client, {"experiment": "paper-table2", "seeds": 1, "steps": 100, "particles": 10})
        assert wait_sim(client, again["id"])["state"] == "succeeded"
