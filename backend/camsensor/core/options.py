"""The options of an analysis, validated without loading OpenCV.

The web process checks a request's options here before it queues the job, so a bad option is a
4xx in the core's own words; detection (and with it cv2) only ever loads in a worker.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .calibration import check_fix
from .camera_models import MODELS
from .detector_noise_model import parse_detectors
from .groups import bin_edges_m
from .image_bootstrap import DEFAULT_N_RESAMPLES, DEFAULT_SEED
from .range_model import FORMS
from .residuals import RANGE_KINDS

__all__ = ["AnalysisOptions"]

FIT_GROUPS = ("auto", "tag", "measured")


@dataclass
class AnalysisOptions:
    model: str = "opencv5"
    fix_aspect_ratio: bool = False
    fix: tuple[str, ...] = ()      # parameters held (OpenCV's CALIB_FIX_*): k1..k6, tangential, principal_point, aspect_ratio
    board_warp: bool = False       # also estimate the board's bow (mrcal's calobject_warp), see calibration.BoardWarp
    range_bins: str | int | list[float] = "auto"
    range_kind: str = "euclidean"
    outlier_k: float = 3.0
    exclude: tuple[str, ...] = ()
    alpha: float = 0.05
    fit_groups: str = "auto"       # which groups feed sigma(range): tags when >= 2 tagged sessions
    range_form: str = "auto"       # the form of R(range): "auto" = QAIC's choice, or one forced; alternatives always reported
    bootstrap_seed: int = DEFAULT_SEED   # image-bootstrap intervals are seeded, so a re-run gives the same file
    bootstrap_resamples: int = DEFAULT_N_RESAMPLES
    validation_folds: int = 5      # k of the cross-validation by image (trust.py); 0 skips it
    detector_noise: tuple[str, ...] = ()   # front-end features to measure on the images: orb, fast, klt, sift

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown camera model {self.model!r}: use one of {', '.join(MODELS)}")
        if self.range_kind not in RANGE_KINDS:
            raise ValueError(f"unknown range kind {self.range_kind!r}: use one of {', '.join(RANGE_KINDS)}")
        if self.fit_groups not in FIT_GROUPS:
            raise ValueError(f"unknown fit_groups {self.fit_groups!r}: use one of {', '.join(FIT_GROUPS)}")
        if not (isinstance(self.outlier_k, (int, float)) and math.isfinite(self.outlier_k) and self.outlier_k > 0):
            raise ValueError(f"outlier_k must be a positive number of sigmas, got {self.outlier_k!r}")
        if not (isinstance(self.alpha, float) and 0 < self.alpha < 0.5):
            raise ValueError(f"alpha must be a significance level between 0 and 0.5, got {self.alpha!r}")
        if self.range_form not in FORMS + ("auto",):
            raise ValueError(f"unknown range-model form {self.range_form!r}; use one of {', '.join(FORMS + ('auto',))}")
        if not (isinstance(self.bootstrap_seed, int) and not isinstance(self.bootstrap_seed, bool)
                and 0 <= self.bootstrap_seed < 2**32):
            raise ValueError(f"bootstrap_seed must be a whole number from 0 to 2^32 - 1, got {self.bootstrap_seed!r}")
        if not (isinstance(self.bootstrap_resamples, int) and not isinstance(self.bootstrap_resamples, bool)
                and 99 <= self.bootstrap_resamples <= 20_000):
            raise ValueError("bootstrap_resamples must be a whole number from 99 to 20000 (999 gives stable 95% "
                             f"intervals), got {self.bootstrap_resamples!r}")
        if not (isinstance(self.validation_folds, int) and not isinstance(self.validation_folds, bool)
                and (self.validation_folds == 0 or 2 <= self.validation_folds <= 20)):
            raise ValueError("validation_folds must be 0 (skip the cross-validation) or a fold count from 2 to 20, "
                             f"got {self.validation_folds!r}")
        self.exclude = tuple(self.exclude)
        self.detector_noise = parse_detectors(self.detector_noise)
        self.fix = check_fix(self.model, self.fix)
        if not isinstance(self.board_warp, bool):
            raise ValueError(f"board_warp must be true or false, got {self.board_warp!r}")
        if isinstance(self.range_bins, list):
            self.range_bins = [float(e) for e in self.range_bins]
        bin_edges_m(np.ones(1), self.range_bins)   # "auto", a count 1..50, or increasing non-negative edges

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["exclude"] = list(self.exclude)
        out["fix"] = list(self.fix)
        out["detector_noise"] = list(self.detector_noise)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AnalysisOptions:
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown analysis option(s): {', '.join(sorted(unknown))}")
        return cls(**data)
