"""/api/simulations: the SLAM sensitivity study (docs/slam.md) as jobs like analyses.

POST starts one (202), GET /api/simulations/{id} shows its state and progress, cancel stops
it, /result is the experiment's result JSON (settings, paired_differences, timeseries,
trajectories, config, seeds). The `visual` experiment runs on a built-in sensor model or on
the fitted model of a succeeded analysis, which is copied into the simulation when it starts.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter
from fastapi.responses import Response
from pydantic import BaseModel, Field, field_validator, model_validator

from ..simulation_jobs import BUILTIN_MODELS, DEFAULT_STEPS, experiment_config
from ..store import Conflict, InvalidInput, NotFound, repo, simulations
from .deps import Conn, RunnerDep
from .errors import RESPONSES
from .schemas import AnalysisState, _Strict

router = APIRouter(prefix="/api/simulations", tags=["simulations"], responses=RESPONSES)

EXPERIMENTS = ("paper-table2", "visual")
MAX_SEEDS = 50
MAX_STEPS = 20_000        # two laps of the map end a run at about 17,400 steps anyway
MAX_PARTICLES = 1000


def _bounded(value, lo: int, hi: int, hint: str = ""):
    if value is not None and not lo <= value <= hi:
        raise ValueError(f"must be between {lo} and {hi} (got {value}){hint}")
    return value


class SimulationCreate(_Strict):
    experiment: str = Field(examples=["paper-table2"], description="paper-table2 | visual")
    seeds: int = Field(default=10, description=f"paired seeds 0..N-1 (1..{MAX_SEEDS})")
    steps: int | None = Field(default=None, description=f"control steps per run (default {DEFAULT_STEPS}, "
                                                        "the paper's; the full length takes minutes)")
    particles: int | None = Field(default=None, description="paper-table2: FastSLAM particles (default 100)")
    association: str | None = Field(default=None, description="paper-table2: known | unknown (default known)")
    analysis_id: int | None = Field(default=None, description="visual: use this succeeded analysis' sensor model")
    builtin_model: str | None = Field(default=None, description="visual: paper-bands (default) | increasing")

    @field_validator("seeds", "steps", "particles", "analysis_id", mode="before")
    @classmethod
    def _whole_number(cls, v):
        if isinstance(v, bool):   # JSON true would otherwise count as 1
            raise ValueError("must be a whole number")
        return v

    @field_validator("experiment")
    @classmethod
    def _experiment(cls, v):
        if v not in EXPERIMENTS:
            raise ValueError(f"must be 'paper-table2' or 'visual' (got {v!r})")
        return v

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v):
        return _bounded(v, 1, MAX_SEEDS, "; a few seeds give a quick look, 20 or more firm intervals")

    @field_validator("steps")
    @classmethod
    def _steps(cls, v):
        return _bounded(v, 1, MAX_STEPS, f"; the paper's run is {DEFAULT_STEPS}")

    @field_validator("particles")
    @classmethod
    def _particles(cls, v):
        return _bounded(v, 1, MAX_PARTICLES)

    @field_validator("association")
    @classmethod
    def _association(cls, v):
        if v is not None and v not in ("known", "unknown"):
            raise ValueError(f"must be 'known' or 'unknown' (got {v!r})")
        return v

    @field_validator("builtin_model")
    @classmethod
    def _builtin(cls, v):
        if v is not None and v not in BUILTIN_MODELS:
            raise ValueError(f"must be 'paper-bands' or 'increasing' (got {v!r})")
        return v

    @model_validator(mode="after")
    def _fits_experiment(self):
        if self.experiment == "paper-table2" and (self.analysis_id is not None or self.builtin_model is not None):
            raise ValueError("analysis_id and builtin_model apply to experiment 'visual' only")
        if self.experiment == "visual" and (self.particles is not None or self.association is not None):
            raise ValueError("particles and association apply to experiment 'paper-table2' only "
                             "(visual runs EKF-SLAM with known association)")
        if self.analysis_id is not None and self.builtin_model is not None:
            raise ValueError("give analysis_id or builtin_model, not both")
        return self


class Simulation(BaseModel):
    id: int
    experiment: Literal["paper-table2", "visual"]
    state: AnalysisState
    progress: float
    stage: str
    message: str = Field(description="the reason if it failed / was interrupted; a one-line summary if it succeeded")
    seeds: int
    steps: int
    particles: int | None
    association: str | None
    analysis_id: int | None
    builtin_model: str | None
    model_source: str | None = Field(description="visual: which sensor model R(range) comes from")
    created_utc: str
    started_utc: str | None
    finished_utc: str | None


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
def cancel_simulation(simulation_id: int, conn: Conn):
    return simulations.cancel_simulation(conn, simulation_id)


@router.get("/{simulation_id}/result", responses={200: {"content": {"application/json": {}},
                                                         "description": "the result JSON of docs/slam.md"}})
def simulation_result(simulation_id: int, conn: Conn):
    """The experiment's result: settings.<name>.metrics.<metric> = {mean, ci95, sd, n},
    paired_differences, timeseries, trajectories (the median-error seed), config, seeds.
    409 with the reason if the simulation has no result."""
    return Response(simulations.result_json(conn, simulation_id), media_type="application/json")
