"""Request and response bodies (pydantic). Validators raise ValueError with the words the
user sees; errors.py turns them into one-line 422 messages like "range_cm: lo must be
smaller than hi". Every request body is `_Strict`: an unknown key is a 422, never ignored
(a misspelt {"edges": [100]} must not split at the automatic gaps)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator

from ..core.board import BoardSpec
from ..core.options import AnalysisOptions
from ..core import text_policy

MAX_RANGE_CM = 100_000.0
MIN_RANGE_CM = 0.1   # 1 mm: nearer than any lens focuses (and below it the cm display rounds to 0)
AnalysisState = Literal["queued", "running", "succeeded", "failed", "interrupted", "cancelled"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def validate_range_cm(value):
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError("must be two numbers [lo, hi] in cm, or null for an untagged session")
    lo, hi = value
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)):
        raise ValueError("must be two numbers [lo, hi] in cm")
    lo, hi = _as_float(lo), _as_float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("lo and hi must be finite numbers")
    if lo <= 0:
        raise ValueError("lo must be greater than 0 cm")
    if lo < MIN_RANGE_CM:
        raise ValueError(f"lo must be at least {MIN_RANGE_CM:g} cm (1 mm)")
    if lo >= hi:
        raise ValueError("lo must be smaller than hi")
    if hi > MAX_RANGE_CM:
        raise ValueError(f"hi must be at most {MAX_RANGE_CM:g} cm (1 km)")
    return [float(lo), float(hi)]


def _as_float(value) -> float:
    """JSON integers have no size limit; one beyond float range is +-inf (then refused as not finite)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


# What BoardSpec.from_dict reads (and to_dict writes: a board read back from the API goes back in).
def validate_board(value) -> BoardSpec:
    if isinstance(value, BoardSpec):
        return value
    return BoardSpec.from_user_dict(value)   # its ValueError messages are written for users


# --- shared field types: each rule written once, for Create and Patch alike ------------

def _refuse_null(hint: str) -> BeforeValidator:
    """For Patch fields: leaving a field out keeps it, an explicit null is a mistake worth naming."""
    def check(v):
        if v is None:
            raise ValueError(hint)
        return v
    return BeforeValidator(check)


check_session_label = text_policy.check_label   # the one rule for a label: create, rename, split, the CLI
ProjectName = Annotated[str, AfterValidator(lambda v: text_policy.check_name(v, 200))]
Notes = Annotated[str, AfterValidator(lambda v: text_policy.check_name(v, 10_000, allow_empty=True, multiline=True))]
SessionLabel = Annotated[str, AfterValidator(check_session_label)]
RangeCm = Annotated[Any, AfterValidator(validate_range_cm)]
Board = Annotated[Any, AfterValidator(validate_board)]


# --- projects --------------------------------------------------------------------------

class ProjectCreate(_Strict):
    name: ProjectName = Field(examples=["Lab camera, March"])
    notes: Notes = ""


class ProjectPatch(_Strict):
    name: Annotated[ProjectName | None, _refuse_null("must be a string (leave it out to keep the current name)")] = None
    notes: Annotated[Notes | None, BeforeValidator(lambda v: "" if v is None else v)] = None


class AnalysisRef(BaseModel):
    id: int
    state: AnalysisState


class Project(BaseModel):
    id: int
    name: str
    notes: str
    created_utc: str
    updated_utc: str
    n_sessions: int
    n_images: int
    latest_analysis: AnalysisRef | None


# --- sessions --------------------------------------------------------------------------

BOARD_EXAMPLE = {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}


class SessionCreate(_Strict):
    label: SessionLabel = Field(examples=["60-90cm"])
    range_cm: RangeCm = Field(default=None, examples=[[60, 90]],
                              description="[lo, hi] distance band in cm the images were shot at, or null")
    board: Board = Field(examples=[BOARD_EXAMPLE],
                         description='{"type": "chessboard"|"charuco", "cols", "rows", "square_mm", '
                                     '"marker_mm"?, "dictionary"?} (inner corners)')


class SessionPatch(_Strict):
    label: Annotated[SessionLabel | None, _refuse_null("must be a string (leave it out to keep the current label)")] = None
    range_cm: RangeCm = None
    board: Annotated[Board, _refuse_null("must be an object like " + str(BOARD_EXAMPLE).replace("'", '"'))] = None


class SplitBody(_Strict):
    edges_cm: list[float] | None = Field(None, description="split at these distances (cm); null: at the gaps "
                                                              "between the measured distances")
    label_prefix: Annotated[str | None, AfterValidator(lambda v: None if v is None else text_policy.check_name(v, 80))] \
        = Field(None, description="the new sessions' labels start with it (default: the session's label)")


class Session(BaseModel):
    id: int
    project_id: int
    label: str
    range_cm: list[float] | None
    board: dict
    board_text: str
    n_images: int
    n_excluded: int
    created_utc: str


# --- images ----------------------------------------------------------------------------

class DetectionStatus(BaseModel):
    status: Literal["pending", "found", "not_found"]
    reason: str | None
    n_corners: int
    detector: str | None
    kind: str | None = Field(None, description="a failed detection's kind (core/failure_kinds.py): no_board, "
                             "board_unusable, unreadable, too_large, duplicate, other")
    phrase: str | None = Field(None, description="that kind in words, the same everywhere (e.g. \"no board found\")")


class Image(BaseModel):
    id: int
    session_id: int
    name: str
    format: str
    width_px: int
    height_px: int
    size_bytes: int
    sha256: str
    excluded: bool
    created_utc: str
    file_url: str
    detection: DetectionStatus


class ImagePatch(_Strict):
    excluded: bool


class ImagesPatch(_Strict):
    image_ids: list[int] = Field(min_length=1, max_length=10_000, description="images of this project")
    excluded: bool


class UploadItem(BaseModel):
    name: str
    status: Literal["stored", "duplicate", "rejected"]
    reason: str | None
    message: str
    phrase: str | None = Field(None, description="a rejected file's kind of failure in words (core/failure_kinds.py)")
    image_id: int | None
    also_in: list[dict] = Field(default_factory=list, description="the same photo in other sessions of the "
                                "project: image_id, session_id, session, name, excluded, counts (the copy the "
                                "next analysis uses)")


class UploadResult(BaseModel):
    results: list[UploadItem]
    stored: int
    duplicate: int
    rejected: int
    project_id: int
    used_bytes: int = Field(description="image bytes the project holds now")
    quota_bytes: int = Field(description="what it may hold (CAMSENSOR_PROJECT_QUOTA_MB)")


# --- analyses --------------------------------------------------------------------------

class AnalysisCreate(_Strict):
    model: str = Field(default="opencv5", description="paper | radtan | opencv5 | rational | fisheye")
    fix_aspect_ratio: bool = False
    fix: list[str] = Field(default=[], description="parameters held, as OpenCV's CALIB_FIX_* flags: k1..k6, "
                                                   "tangential, principal_point, aspect_ratio")
    board_warp: bool = Field(default=False, description="also estimate the board's bow (mm), like mrcal")
    range_bins: str | int | list[float] = Field(
        default="auto", description='measured-range bins: "auto", a count, or bin edges in metres')
    range_kind: str = Field(default="euclidean", description="euclidean | depth")
    outlier_k: float = 3.0
    alpha: float = 0.05
    fit_groups: str = Field(default="auto", description="auto | tag | measured: which groups feed sigma(range)")
    range_form: str = Field(default="auto", description="the sigma(range) form: auto (chosen by QAIC, the default) "
                                                        "or one of constant, inverse, linear, quadratic to force it")
    validation_folds: int = Field(default=5, description="k of the cross-validation by image (0 skips it)")
    bootstrap_seed: int = Field(default=0, description="seed of the image bootstrap (intervals are reproducible)")
    bootstrap_resamples: int = Field(default=999, description="image-bootstrap resamples (99-20000)")
    detector_noise: list[str] = Field(default=[], description="front-end features whose pixel noise is measured "
                                                              "on the images: orb, fast, klt, sift")
    session_ids: list[int] | None = Field(default=None, description="analyse only these sessions (default: all)")

    def options(self) -> dict:
        return self.model_dump(exclude={"session_ids"})

    @model_validator(mode="after")
    def _check_options(self):
        AnalysisOptions.from_dict(self.options())   # a 4xx now, in the core's words, not a failed job later
        return self


class DetectionCounts(BaseModel):
    computed: int
    cached: int


class Analysis(BaseModel):
    id: int
    project_id: int
    state: AnalysisState
    progress: float
    stage: str
    message: str
    options: dict
    session_ids: list[int] | None
    n_images: int
    rerun_of: int | None
    detections: DetectionCounts
    created_utc: str
    started_utc: str | None
    finished_utc: str | None


# --- simulations -----------------------------------------------------------------------

DEFAULT_STEPS = 8225        # the paper's run
BUILTIN_MODELS = ("paper-bands", "increasing")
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


class Error(BaseModel):
    """Every 4xx/5xx answer of the API: one line a user can act on."""
    detail: str


class ExecutorHealth(BaseModel):
    kind: str = Field(description="where jobs run: local (a process pool here) or dask (a cluster)")
    workers: int = Field(description="worker processes available now (dask: connected to the scheduler)")
    scheduler: str | None = Field(None, description="the Dask scheduler's address; null for local")
    message: str | None = Field(None, description="why there are no workers, when there are none")


class Health(BaseModel):
    status: str
    version: str
    db: str
    executor: ExecutorHealth | None = None
    demo_creating: bool = False   # the demo project is being rendered (a fresh data dir's first minute)
