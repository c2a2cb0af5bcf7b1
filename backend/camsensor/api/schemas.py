"""Request and response bodies (pydantic). Validators raise ValueError with the words the
user sees; errors.py turns them into one-line 422 messages like "range_cm: lo must be
smaller than hi"."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..core.board import BoardSpec

MAX_RANGE_CM = 100_000.0
MIN_RANGE_CM = 0.1   # 1 mm: nearer than any lens focuses (and below it the cm display rounds to 0)
AnalysisState = Literal["queued", "running", "succeeded", "failed", "interrupted", "cancelled"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _clean_text(value: str, max_chars: int, allow_empty: bool = False) -> str:
    value = value.strip()
    if not value and not allow_empty:
        raise ValueError("must not be empty")
    if len(value) > max_chars:
        raise ValueError(f"{len(value)} characters is too long, the limit is {max_chars}")
    if "\x00" in value:
        raise ValueError("must not contain NUL characters")
    return value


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


def validate_board(value) -> BoardSpec:
    if isinstance(value, BoardSpec):
        return value
    return BoardSpec.from_dict(value)   # its ValueError messages are written for users


# --- projects --------------------------------------------------------------------------

class ProjectCreate(_Strict):
    name: str = Field(examples=["Lab camera, March"])
    notes: str = ""

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        return _clean_text(v, 200)

    @field_validator("notes")
    @classmethod
    def _notes(cls, v):
        return _clean_text(v, 10_000, allow_empty=True)


class ProjectPatch(_Strict):
    name: str | None = None
    notes: str | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if v is None:
            raise ValueError("must be a string (leave it out to keep the current name)")
        return _clean_text(v, 200)

    @field_validator("notes")
    @classmethod
    def _notes(cls, v):
        return _clean_text(v or "", 10_000, allow_empty=True)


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
    label: str = Field(examples=["60-90cm"])
    range_cm: Any = Field(default=None, examples=[[60, 90]],
                          description="[lo, hi] distance band in cm the images were shot at, or null")
    board: Any = Field(examples=[BOARD_EXAMPLE],
                       description='{"type": "chessboard"|"charuco", "cols", "rows", "square_mm", '
                                   '"marker_mm"?, "dictionary"?} (inner corners)')

    @field_validator("label")
    @classmethod
    def _label(cls, v):
        return _clean_text(v, 100)

    @field_validator("range_cm")
    @classmethod
    def _range(cls, v):
        return validate_range_cm(v)

    @field_validator("board")
    @classmethod
    def _board(cls, v):
        return validate_board(v)


class SessionPatch(_Strict):
    label: str | None = None
    range_cm: Any = None
    board: Any = None

    @field_validator("label")
    @classmethod
    def _label(cls, v):
        if v is None:
            raise ValueError("must be a string (leave it out to keep the current label)")
        return _clean_text(v, 100)

    @field_validator("range_cm")
    @classmethod
    def _range(cls, v):
        return validate_range_cm(v)

    @field_validator("board")
    @classmethod
    def _board(cls, v):
        if v is None:
            raise ValueError("must be an object like " + str(BOARD_EXAMPLE).replace("'", '"'))
        return validate_board(v)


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


class UploadItem(BaseModel):
    name: str
    status: Literal["stored", "duplicate", "rejected"]
    reason: str | None
    message: str
    image_id: int | None


class UploadResult(BaseModel):
    results: list[UploadItem]
    stored: int
    duplicate: int
    rejected: int


# --- analyses --------------------------------------------------------------------------

class AnalysisCreate(_Strict):
    model: str = Field(default="opencv5", description="paper | opencv5 | rational | fisheye")
    fix_aspect_ratio: bool = False
    range_bins: str | int | list[float] = Field(
        default="auto", description='measured-range bins: "auto", a count, or bin edges in metres')
    range_kind: str = Field(default="euclidean", description="euclidean | depth")
    outlier_k: float = 3.0
    alpha: float = 0.05
    fit_groups: str = Field(default="auto", description="auto | tag | measured: which groups feed sigma(range)")
    range_form: str = "linear"
    session_ids: list[int] | None = Field(default=None, description="analyse only these sessions (default: all)")

    def options(self) -> dict:
        return self.model_dump(exclude={"session_ids"})

    @model_validator(mode="after")
    def _check_options(self):
        from ..core.analysis import AnalysisOptions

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


class Error(BaseModel):
    """Every 4xx/5xx answer of the API: one line a user can act on."""
    detail: str


class Health(BaseModel):
    status: str
    version: str
    db: str
