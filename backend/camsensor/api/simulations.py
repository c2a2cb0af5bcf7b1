"""/api/simulations: the SLAM sensitivity study (docs/slam.md) as jobs like analyses.

POST starts one (202), GET /api/simulations/{id} shows its state and progress, cancel stops
it, /result is the experiment's result JSON (settings, paired_differences, timeseries,
trajectories, config, seeds). The `visual` experiment runs on a built-in sensor model or on
the fitted model of a succeeded analysis, which is copied into the simulation when it starts.
"""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from ..store import Conflict, InvalidInput, NotFound, repo, simulations
from .deps import Conn, RunnerDep
from .errors import RESPONSES
from .bodies import DEFAULT_STEPS, Simulation, SimulationCreate

router = APIRouter(prefix="/api/simulations", tags=["simulations"], responses=RESPONSES)


def experiment_config(experiment: str, steps: int, particles: int | None, association: str | None,
                      sensor_model: dict | str | None) -> dict:
    """The run_experiment config for an API request: n_steps always, the other options when given
    (the same keys as `camsensor simulate`'s cli.simulate._config, which has more options)."""
    config: dict = {"n_steps": int(steps)}
    if particles is not None:
        config["n_particles"] = int(particles)
    if association is not None:
        config["association"] = association
    if experiment == "visual" and sensor_model is not None:
        config["sensor_model"] = sensor_model
    return config



def _fitted_model(conn, analysis_id: int) -> tuple[dict, str]:
    """The sensor model of a succeeded analysis, checked to drive the simulation; and its description."""
    from ..core.slam.sensor_adapter import noise_model_from_sensor_dict

    try:
        doc = repo.get_result(conn, analysis_id)
    except NotFound as exc:
        raise InvalidInput(f"analysis_id: {exc}") from None
    except Conflict as exc:
        raise Conflict(f"analysis_id: {exc}; choose a succeeded analysis") from None
    model = doc.get("sensor_model")
    try:
        noise_model_from_sensor_dict(model)
    except ValueError as exc:
        raise InvalidInput(f"analysis_id: the sensor model of analysis {analysis_id} cannot drive the "
                           f"simulation ({exc})") from None
    project = repo.analysis_inputs(conn, analysis_id)["project_name"]
    return model, f"analysis {analysis_id} ({project})"


@router.post("", status_code=202, response_model=Simulation)
def create_simulation(body: SimulationCreate, conn: Conn, runner: RunnerDep):
    """Queue a simulation over paired seeds 0..seeds-1. Poll GET /api/simulations/{id} until it ends,
    then GET /api/simulations/{id}/result. The paper's full 8225 steps take minutes; use fewer
    steps (and seeds) for a quick look."""
    steps = body.steps if body.steps is not None else DEFAULT_STEPS
    sensor_model, source = None, None
    if body.experiment == "visual":
        if body.analysis_id is not None:
            sensor_model, source = _fitted_model(conn, body.analysis_id)
        else:
            sensor_model = body.builtin_model or "paper-bands"
            source = f"built-in {sensor_model}"
    request = {**body.model_dump(), "steps": steps, "model_source": source}
    config = experiment_config(body.experiment, steps, body.particles, body.association, sensor_model)
    simulation = simulations.create_simulation(conn, body.experiment, request, config, list(range(body.seeds)))
    runner.submit_simulation(simulation["id"])
    return simulation


@router.get("", response_model=list[Simulation])
def list_simulations(conn: Conn):
    """Newest first."""
    return simulations.list_simulations(conn)


@router.get("/{simulation_id}", response_model=Simulation)
def get_simulation(simulation_id: int, conn: Conn):
    return simulations.get_simulation(conn, simulation_id)


@router.post("/{simulation_id}/cancel", response_model=Simulation)
def cancel_simulation(simulation_id: int, conn: Conn, runner: RunnerDep):
    """Cancel a queued or running simulation (its task stops at its next progress point); 409 if it has ended."""
    simulation = simulations.cancel_simulation(conn, simulation_id)
    runner.cancel("simulation", simulation_id)
    return simulation


@router.get("/{simulation_id}/result", responses={200: {"content": {"application/json": {}},
                                                         "description": "the result JSON of docs/slam.md"}})
def simulation_result(simulation_id: int, conn: Conn):
    """The experiment's result: settings.<name>.metrics.<metric> = {mean, ci95, sd, n},
    paired_differences, timeseries, trajectories (the median-error seed), config, seeds.
    409 with the reason if the simulation has no result."""
    return Response(simulations.result_json(conn, simulation_id), media_type="application/json")
