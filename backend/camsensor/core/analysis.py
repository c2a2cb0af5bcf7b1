"""The pipeline: detections -> calibration -> residuals -> range groups -> statistics -> sensor model.

Each stage is a plain function of the previous stage's output; `run_analysis` strings
them together and returns one JSON-safe result document (see docs/core-contracts.md).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
from .special import gammaincinv   # chi2.ppf(q, dof) = 2 gammaincinv(dof / 2, q), as scipy.stats
                                      # computes it; not scipy.stats: its import costs seconds

from .board import BoardSpec
from .board_size import check_board_size, check_plausible_camera
from .calibration import CalibrationResult, Initial, View, calibrate
from .colour_offset import colour_offset_figure
from .corner_uncertainty import covariance_columns
from .detection import Detection
from .failure_kinds import PHRASES, failure_phrase
from .group_stats import group_statistics
from .normality import henze_zirkler_test
from .observation_model import Residuals, fit_terms, radius_x, tilt_x
from .image_bootstrap import GROUP_CI95_KIND, ImageSums, resample_counts, studentized_group_ci95
from .groups import (Group, bin_edges_m, measured_groups, parse_range_tag, tag_groups,
                     validate_range_m)
from .options import AnalysisOptions
from .range_model import GroupSigma, RangeModel, fit_range_model
from .residuals import CornerResiduals, compute_residuals, flag_outliers_by_range
from .sensor_model import build_sensor_model
from .trust import trust_analysis
from .validation import METHOD as VALIDATION_METHOD
from .validation import cross_validate

__all__ = [
    "SessionInput", "ImageInput", "AnalysisOptions", "run_analysis", "parse_range_tag", "Executor",
    "FOLD_STEP_TOL_STD", "NoiseFit", "Pending", "group_and_fit", "range_groups",
]

MIN_IMAGES = 3
FOLD_STEP_TOL_STD = (0.05, 0.3)   # the cross-validation folds' convergence: calibrate(step_tol_std=...)
RESULT_SCHEMA = "camsensor.analysis/1"

Progress = Callable[[str, float], None]


class Pending(Protocol):
    """A submitted call: its result() waits for it."""

    def result(self) -> Any: ...


class Executor(Protocol):
    """What run_analysis submits the cross-validation to (concurrent.futures' executors, the CLI's fork)."""

    def submit(self, fn: Callable[[], Any], /) -> Pending: ...


@dataclass
class SessionInput:
    label: str
    range_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.range_m is not None:
            self.range_m = validate_range_m(self.range_m, f"of session {self.label}")


@dataclass
class ImageInput:
    name: str
    session: str
    detection: Detection


def run_analysis(board: BoardSpec, sessions: list[SessionInput], images: list[ImageInput],
                 options: AnalysisOptions | None = None, progress: Progress | None = None,
                 inputs: dict[str, Any] | None = None, plot_data: bool = True, executor: Executor | None = None,
                 pixels: Callable[[str], np.ndarray] | None = None,
                 calibration: CalibrationResult | None = None) -> dict[str, Any]:
    """Analyse detected images into the result document: the whole method of the paper.

    Calibrate from all used images, compute each corner's residual and range, group the
    residuals by session tag and by measured range, test normality and estimate R per
    group, fit sigma(range) and assemble the sensor model.

    Parameters
    ----------
    board : BoardSpec
        The board in the images.
    sessions : list of SessionInput
        Unique labels, each with its range tag `range_m` = (lo, hi) metres or None.
    images : list of ImageInput
        Each with its session label and `Detection` (from `detect_bytes`, or given
        corners); images whose board was not found are reported, not used.
    options : AnalysisOptions, optional
        Camera model, range bins, outlier rule, alpha, exclusions, range-model form.
    progress : callable, optional
        Called as progress(stage, fraction) with fraction in 0..1.
    inputs : dict, optional
        Provenance recorded in the sensor model (e.g. file names).
    plot_data : bool, optional
        False leaves out what only the dashboard and the report draw, when no one will read
        it (the CLI writing only the sensor model): "corners" (every corner's pixel, residual
        and range as columns: 0.25-0.7 s of list building at 20k-70k corners),
        "systematic_field" (the smooth field per corner) and each group's "qq", "hist" and
        "scatter"; every other key is the same.
    executor : concurrent.futures.Executor-like, optional
        Anything with submit(fn) -> an object with result(): the cross-validation is submitted
        to it and runs while the statistics are computed (the result is the same; the CLI
        passes a fork of the process). None runs it in line.
    pixels : callable, optional
        pixels(image name) -> (h, w) uint8 gray image: what `options.detector_noise` measures the
        front-end features on (detector_noise.py); without it that section says it was skipped.
    calibration : CalibrationResult, optional
        A calibration of exactly the images this analysis uses, in their order (one camera's
        share of a rig's joint solve, rig_calibration.RigCalibration.camera_calibration): used
        instead of calibrating these images alone.

    Returns
    -------
    dict
        The JSON-safe result document (schema "camsensor.analysis/1"): "sensor_model"
        (the exportable model, see `load_model`), "images", "corners", "groups",
        "fit_source", "range_plot", "warnings", and the inputs echoed back.

    Raises
    ------
    ValueError
        When it cannot run: duplicate session labels, images of unknown sessions,
        fewer than 3 usable images, or a calibration that fails (see `calibrate`).

    References
    ----------
    .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and Robot Vision (CRV), 2007: the reprojection errors (eq. 4-6), Geary's test (eq. 7-9) and R
       against range (eq. 20-21); docs/method.md lists the errata followed.
    .. [2] Zhang, Z., "A flexible new technique for camera calibration", IEEE Transactions on
       Pattern Analysis and Machine Intelligence 22(11), 1330-1334, 2000 (the calibration).
    .. [3] Geary, R. C., "The ratio of the mean deviation to the standard deviation as a test of
       normality", Biometrika 27(3/4), 310-332, 1935.

    Examples
    --------
    Six images, two per range band, of exact corners plus 0.3 px noise:

    >>> import numpy as np
    >>> from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    >>> from camsensor.core.board import BoardSpec
    >>> from camsensor.core.detection import Detection
    >>> from camsensor.core.synthetic import default_camera, project_corners, random_poses
    >>> board, cam, rng = BoardSpec.chessboard(9, 6, 20.0), default_camera("paper"), np.random.default_rng(0)
    >>> sessions = [SessionInput("60-90cm", (0.6, 0.9)), SessionInput("90-120cm", (0.9, 1.2)),
    ...             SessionInput("120-150cm", (1.2, 1.5))]
    >>> images = []
    >>> for s in sessions:
    ...     for i, T in enumerate(random_poses(board, cam, s.range_m, 2, rng)):
    ...         uv, ids, _ = project_corners(cam, board, T)
    ...         det = Detection(f"{s.label}-{i}", True, None, (640, 480), uv + rng.normal(0, 0.3, uv.shape), ids)
    ...         images.append(ImageInput(det.name, s.label, det))
    >>> result = run_analysis(board, sessions, images, AnalysisOptions(model="paper"))
    >>> result["schema"], result["fit_source"], len(result["images"])
    ('camsensor.analysis/1', 'tag', 6)
    >>> sigma = result["sensor_model"]["range_model"]["b_px"] + result["sensor_model"]["range_model"]["a_px_per_m"]
    >>> 0.2 < sigma < 0.4                            # sigma(1 m) near the 0.3 px put in
    True
    """
    options = options or AnalysisOptions()
    progress = progress or _no_progress
    session_index = _check_sessions(sessions, images)

    progress("select images", 0.0)
    check_board_size(board, [img.detection for img in images])   # a wrong board size is refused
    image_rows, used = _select_images(images, options)
    if len(used) < MIN_IMAGES:
        raise ValueError(_too_few_images_message(image_rows, len(used)))
    image_size_px = cast("tuple[int, int]", used[0].detection.image_size_px)   # found: it has its size
    flat_views = [View(img.name, board.object_points_m(img.detection.ids), img.detection.corners_px,
                       img.detection.ids) for img in used]

    progress("calibrate", 0.05)
    if calibration is None:
        calibration = calibrate(flat_views, image_size_px, model=options.model,
                                fix_aspect_ratio=options.fix_aspect_ratio, fix=options.fix,
                                board_warp=options.board_warp,
                                progress=lambda f: progress("calibrate", 0.05 + 0.55 * float(f)))
    elif len(calibration.T_cam_board) != len(flat_views):
        raise ValueError(f"the given calibration has {len(calibration.T_cam_board)} board poses for "
                         f"{len(flat_views)} usable images")
    check_plausible_camera(calibration.camera, board, [img.detection for img in images], options.fix_aspect_ratio)
    views = _as_calibrated(calibration, flat_views)

    progress("residuals", 0.6)
    corners = compute_residuals(calibration.camera, views, calibration.T_cam_board, options.range_kind,
                                leverage=calibration.leverage)
    session_of_view = np.array([session_index[img.session] for img in used])
    tagged, measured = range_groups(corners, session_of_view, sessions, options.range_bins)
    outlier = flag_outliers_by_range(corners.residual_px, [g.index for g in measured], options.outlier_k)
    colour = colour_offset_figure(corners.residual_px, corners.corner_id, corners.view_index, board,
                                  [img.detection.colour_offset_px for img in used])
    _fill_image_rows(image_rows, used, calibration, corners, outlier)

    progress("statistics", 0.7)
    all_groups = tagged + measured
    fit_source = _fit_source(options.fit_groups, sessions, tagged)
    # the cross-validation refits folds of images and needs nothing computed below: with an
    # executor it runs beside the statistics (the CLI forks it onto the other core)
    validation_job = _validation_job(calibration, flat_views, session_of_view, sessions, all_groups, fit_source,
                                     image_size_px, options)
    # the bootstrap's generator made first: numpy.random loads on first use (~20 ms), before the
    # validation forks, so a forked copy does not load it again
    boot_rng = np.random.default_rng(options.bootstrap_seed)
    beside = _Beside(executor if options.validation_folds else None, validation_job, corners, all_groups,
                     options.alpha)
    try:
        stats = _group_stats(all_groups, corners, outlier, options.alpha, plot_data, beside.offloaded, progress)
        progress("range model", 0.92)
        noise = group_and_fit(corners, all_groups, fit_source, options.range_form,
                              images=([img.name for img in used], [img.session for img in used]),
                              n_resamples=options.bootstrap_resamples, rng=boot_rng)
        # the image is the unit of replication: the group intervals use the fit's image resamples
        assert noise.sums is not None and noise.weights is not None   # group_and_fit with images keeps both
        _add_group_intervals(stats, ImageSums.from_residuals(corners.residual_px, corners.range_m, corners.view_index,
                                                             *noise.image_args), noise.sums, noise.weights)
        # R per observation: tilt and image radius, each kept only where QAIC prefers it over range alone
        terms = _observation_terms(calibration, corners, all_groups, fit_source, used, options, boot_rng)

        progress("trust", 0.94)
        trust = trust_analysis(
            calibration=calibration, views=views, corners=corners, groups=all_groups, stats=stats,
            image_rows=image_rows, used_names=[img.name for img in used], sessions=sessions,
            session_of_view=session_of_view, fit_groups=noise.fit_input, range_model=noise.range_model,
            board=board, image_size_px=image_size_px, validation=beside.validation, options=options,
            field_at_corners=plot_data)
    except BaseException:
        beside.cancel()
        raise
    beside.merge_henze_zirkler(stats)
    warnings = trust.warnings
    sensor_model = build_sensor_model(
        calibration=calibration, options=options, images=image_rows,
        groups=[_strip_plot_data(s) for s in stats], range_model=noise.range_model,
        inputs=inputs or {"board": board.to_dict(), "sessions": [_session_dict(s) for s in sessions]},
        trust={**trust.model_keys, "colour_offset": colour},
    )
    sensor_model["range_model"]["terms"] = terms
    if options.detector_noise:
        progress("detector noise", 0.95)
        sensor_model["detector_noise"] = _detector_noise(board, calibration, used, corners, stats, options, pixels,
                                                         lambda f: progress("detector noise", 0.95 + 0.05 * f))
        if "skipped" in sensor_model["detector_noise"]:   # a new list: trust's own stays as it was
            warnings = warnings + ["detector noise not measured: " + sensor_model["detector_noise"]["skipped"]]
    progress("done", 1.0)
    return {
        "schema": RESULT_SCHEMA,
        "options": options.to_dict(),
        "board": board.to_dict(),
        "sessions": [_session_dict(s) for s in sessions],
        "sensor_model": sensor_model,
        "images": image_rows,
        **({"corners": _corner_columns(corners, outlier, used, image_rows)} if plot_data else {}),
        "groups": stats,
        "fit_source": fit_source,
        "range_plot": _range_plot(stats, noise.sigmas, fit_source, noise.range_model, sensor_model["range_model"]),
        "warnings": warnings,
        "colour_offset": colour,   # the corners' colour-class offset (core/colour_offset.py)
        # per-image sums of the leverage-corrected residuals of every group ("tag:<label>",
        # "measured:<label>"): what core/compare.py resamples
        "image_sums": noise.sums.to_dict(),
        **trust.result_keys,
    }


def _no_progress(stage: str, fraction: float) -> None:
    pass


def _detector_noise(board: BoardSpec, calibration: CalibrationResult, used: list[ImageInput], corners: CornerResiduals,
                    stats: list[dict[str, Any]], options: AnalysisOptions, pixels: Callable[[str], np.ndarray] | None,
                    progress: Callable[[float], None]) -> dict[str, Any]:
    """The detector_noise section: options.detector_noise measured on the used images with the
    calibration's camera and poses, in the measured-range bins, beside the corners' sigma there."""
    if pixels is None:
        return {"skipped": "it needs the images' pixels, which this run did not have (pre-detected corners, or a "
                           "Dask worker)", "detectors": {}}
    from .detector_noise import ImageView, measure_detector_noise

    views, missing = [], []
    for i, img in enumerate(used):
        try:
            views.append(ImageView(img.name, img.session, pixels(img.name), calibration.T_cam_board[i]))
        except (OSError, ValueError):
            missing.append(img.name)
    if not views:
        return {"skipped": "none of the images could be read again", "detectors": {}}
    edges = bin_edges_m(corners.range_m, options.range_bins)
    measured = [s for s in stats if s["source"] == "measured"]
    corner_sigma: list[float | None] | None = (
        [float(np.sqrt(np.mean(np.square(s["noise_sigma_px"])))) for s in measured]
        if len(measured) == len(edges) - 1 else None)
    section = measure_detector_noise(calibration.camera, board, views, options.detector_noise, list(edges),
                                     options.range_kind, corner_sigma, seed=options.bootstrap_seed, progress=progress)
    if missing:
        section["images_not_read"] = missing
    return section


def _observation_terms(calibration: CalibrationResult, corners: CornerResiduals, groups: list[Group], fit_source: str,
                       used: list[ImageInput], options: AnalysisOptions, rng: np.random.Generator) -> dict[str, Any]:
    """observation_model.fit_terms on the corners: tilt from each view's board normal, image radius
    from the principal point, sigma(range) refitted as the analysis fits it (its groups and form)."""
    cam = calibration.camera
    T = np.asarray(calibration.T_cam_board, float)
    variables = {"tilt": tilt_x(corners.points_cam_m, T[corners.view_index, :3, 2]),
                 "radius": radius_x(corners.observed_px, cam.cx, cam.cy, math.sqrt(cam.fx * cam.fy))}

    def range_fit(scaled_px: np.ndarray) -> RangeModel:
        return group_and_fit(Residuals(scaled_px, corners.range_m, corners.view_index), groups, fit_source,
                             options.range_form, per_axis=False).range_model

    terms: dict[str, Any] = fit_terms(corners.standardized_px(), corners.range_m, variables, corners.view_index,
                     ([img.name for img in used], [img.session for img in used]), range_fit, group_and_fit,
                     options.bootstrap_resamples, rng)
    return terms


def _as_calibrated(calibration: CalibrationResult, views: list[View]) -> list[View]:
    """The views with the board as calibrated: bent by the estimated warp (residuals are taken
    against it), unchanged without one."""
    if calibration.board_warp is None:
        return views
    return [View(v.name, calibration.board_points_m(v.object_points_m), v.image_points_px, v.ids) for v in views]


def range_groups(corners: CornerResiduals, session_of_view: npt.ArrayLike, sessions: Sequence[SessionInput],
                 range_bins: str | int | list[float]) -> tuple[list[Group], list[Group]]:
    """-> (one group per tagged session, the measured-range bins) of the corners."""
    tagged = tag_groups(np.asarray(session_of_view)[corners.view_index], sessions)
    return tagged, measured_groups(corners.range_m, bin_edges_m(corners.range_m, range_bins))


@dataclass
class NoiseFit:
    """group_and_fit's result: a GroupSigma per group (None under 2 corners), the fit and, with
    images, the per-image sums and the image-resample counts every interval of the analysis uses."""
    sigmas: list[GroupSigma | None]
    fit_input: list[GroupSigma]
    range_model: RangeModel
    sums: ImageSums | None = None
    weights: np.ndarray | None = None
    # ImageSums.from_residuals' group_index, group_labels, image_names, image_stratum
    image_args: tuple[list[np.ndarray], list[str], list[str], list[str]] | tuple[()] = ()


def group_and_fit(corners: CornerResiduals | Residuals, groups: list[Group], fit_source: str, form: str,
                  images: tuple[list[str], list[str]] | None = None,
                  n_resamples: int = 999, rng: np.random.Generator | None = None, per_axis: bool = True) -> NoiseFit:
    """sigma(range) from grouped residuals: each group's noise sigma (the leverage-corrected
    residuals: sigma(range) describes the corner noise) and the range model fitted to the groups
    of `fit_source`. images: (names, sessions) of the views, in order: the fit's intervals then
    come from the image bootstrap (resampled within sessions, core/image_bootstrap.py); per_axis:
    also fit sigma_u and sigma_v."""
    noise_px = corners.standardized_px()
    sigmas = [GroupSigma.from_residuals(g.label, noise_px[g.index], corners.range_m[g.index])
              if g.index.size >= 2 else None for g in groups]
    chosen = [i for i, (g, s) in enumerate(zip(groups, sigmas)) if g.source == fit_source and s is not None]
    fit_input = cast("list[GroupSigma]", [sigmas[i] for i in chosen])   # chosen: those not None
    if images is None:
        return NoiseFit(sigmas, fit_input, fit_range_model(fit_input, form=form, per_axis=per_axis))
    keys = [f"{g.source}:{g.label}" for g in groups]
    image_args = ([g.index for g in groups], keys, images[0], images[1])
    sums = ImageSums.from_residuals(noise_px, corners.range_m, corners.view_index, *image_args)
    weights = resample_counts(sums.stratum, n_resamples, rng if rng is not None else np.random.default_rng(0))
    model = fit_range_model(fit_input, form=form, n_resamples=n_resamples, weights=weights, per_axis=per_axis,
                            images=sums.select([keys[i] for i in chosen], [groups[i].label for i in chosen]))
    return NoiseFit(sigmas, fit_input, model, sums, weights, image_args)


def _group_stats(groups: list[Group], corners: CornerResiduals, outlier: np.ndarray, alpha: float, plot_data: bool,
                 offloaded: list[int], progress: Progress) -> list[dict[str, Any]]:
    """group_statistics of every group (the Henze-Zirkler test left out of the `offloaded` ones)."""
    noise_px = corners.standardized_px()
    stats = []
    for i, group in enumerate(groups):
        stats.append(group_statistics(group, corners, outlier, alpha, noise_px, plot_data=plot_data,
                                      henze_zirkler=i not in offloaded))
        progress("statistics", 0.7 + 0.2 * (i + 1) / len(groups))
    return stats


class _Beside:
    """Work submitted to an executor beside the statistics: the cross-validation and, to even the
    two out, the Henze-Zirkler tests (O(n^2)) of the tagged groups, about half of all the groups'
    pairs. Without an executor the validation runs in line when asked for, and nothing is offloaded.
    (A group too small for the test gets None from henze_zirkler_test and its "skipped" entry from
    group_statistics.)"""

    def __init__(self, executor: Executor | None, validation_job: Callable[[], dict[str, Any]],
                 corners: CornerResiduals, groups: list[Group], alpha: float) -> None:
        self._job = validation_job
        self._hz: list[dict[str, Any] | None] = []
        self.offloaded = [i for i, g in enumerate(groups) if g.source == "tag"] if executor is not None else []
        residual = corners.residual_px
        indices = [groups[i].index for i in self.offloaded]

        def work() -> tuple[dict[str, Any], list[dict[str, Any] | None]]:
            return validation_job(), [henze_zirkler_test(residual[index], alpha) for index in indices]

        self._pending = executor.submit(work) if executor is not None else None

    def validation(self) -> dict[str, Any]:
        if self._pending is None:
            return self._job()
        doc, self._hz = cast("tuple[dict[str, Any], list[dict[str, Any] | None]]", self._pending.result())   # work()'s
        return doc

    def cancel(self) -> None:
        if self._pending is not None and hasattr(self._pending, "cancel"):   # nobody will read it: stop it
            self._pending.cancel()

    def merge_henze_zirkler(self, stats: list[dict[str, Any]]) -> None:
        """The offloaded tests where group_statistics would have put them."""
        for i, hz in zip(self.offloaded, self._hz):
            if hz is not None and "skipped" not in stats[i]["tests"]["bivariate"]:
                stats[i]["tests"]["bivariate"]["henze_zirkler"] = hz


def _validation_job(calibration: CalibrationResult, views: list[View], session_of_view: np.ndarray,
                    sessions: list[SessionInput], groups: list[Group], fit_source: str, image_size_px: tuple[int, int],
                    options: AnalysisOptions) -> Callable[[], dict[str, Any]]:
    """A call that returns the cross-validation document (validation.py) of this analysis.
    views: the flat board's views (with a board warp, each fold estimates its own)."""
    k = options.validation_folds
    if not k:
        return lambda: {"method": VALIDATION_METHOD, "k": 0, "seed": 0, "skipped": "validation_folds = 0"}
    folds = _Folds(calibration, views, session_of_view, sessions, fit_source, image_size_px, options)
    return lambda: cross_validate(views, session_of_view, calibration, folds.calibrate, folds.noise_model,
                                  range_kind=options.range_kind, groups=groups, k=k)


class _Folds:
    """How the cross-validation fits a fold: the pipeline's own calibration and noise model on
    the fold's images, started from the all-images solution."""

    def __init__(self, calibration: CalibrationResult, views: list[View], session_of_view: np.ndarray,
                 sessions: list[SessionInput], fit_source: str, image_size_px: tuple[int, int],
                 options: AnalysisOptions) -> None:
        self.full, self.sessions, self.fit_source = calibration, sessions, fit_source
        self.session_of_view, self.image_size_px, self.options = session_of_view, image_size_px, options
        bounds = np.concatenate([[0], np.cumsum([len(v.ids) for v in views])])
        self.rows_of_view = {v.name: (i, int(bounds[i]), int(bounds[i + 1])) for i, v in enumerate(views)}

    def calibrate(self, train_views: list[View]) -> CalibrationResult:
        # each fold starts from the all-images solution and stops when the step left is below
        # 0.05 std in the intrinsics (0.3 in every pose), no polishing: one Gauss-Newton step from ~1 std
        # away at 405 images (two below ~50), 0.02 std from the fold's optimum at most. The fold
        # estimates feed a spread of about one std, which comes out at most ~3% low (the last
        # bit of each fold's move not taken; tests/core/test_validation.py), and the held-out
        # images' pose fits. Its leverage (for the fold's noise
        # model) is the all-images fit's: the pose share, nearly all of it, is each image's own;
        # the intrinsics' share (~9 / 2N per residual) grows by a quarter without a fifth of the
        # images, which moved the held-out mean NIS by 6e-4 relative at 39 images, 5e-5 at 405
        # (tests/core/test_validation.py; the QR it saves is a fifth of a fold's time)
        o = self.options
        fold = calibrate(train_views, self.image_size_px, model=o.model, fix_aspect_ratio=o.fix_aspect_ratio,
                         fix=o.fix, board_warp=o.board_warp,
                         initial=_fold_start(self.full, self.rows_of_view, train_views), polish=False,
                         step_tol_std=FOLD_STEP_TOL_STD, leverage=False)
        if fold.leverage is None and self.full.leverage is not None:
            fold.leverage = self.full.leverage[_corner_rows(self.rows_of_view, train_views)]
        return fold

    def noise_model(self, fold_calibration: CalibrationResult, train_views: list[View],
                    view_index: np.ndarray) -> RangeModel:
        """R(range) of the fold: its residuals grouped and fitted as run_analysis does."""
        corners = compute_residuals(fold_calibration.camera, _as_calibrated(fold_calibration, train_views),
                                    fold_calibration.T_cam_board, self.options.range_kind,
                                    leverage=fold_calibration.leverage)
        tagged, measured = range_groups(corners, self.session_of_view[view_index], self.sessions,
                                        self.options.range_bins)
        return group_and_fit(corners, tagged if self.fit_source == "tag" else measured, self.fit_source,
                             self.options.range_form).range_model


def _fold_start(calibration: CalibrationResult, rows_of_view: dict[str, Any], views: list[View]) -> Initial:
    """calibrate(initial=...) for a fold's views: the all-images intrinsics, these views' poses and
    their rows of its residuals and Jacobians (the fold's first normal equations, not recomputed)."""
    poses = [calibration.T_cam_board[rows_of_view[v.name][0]] for v in views]
    if calibration.jacobians is None or calibration.board_warp is not None:   # a warped board: other columns
        return calibration.camera.params, poses
    rows = _corner_rows(rows_of_view, views)
    return calibration.camera.params, poses, tuple(x[rows] for x in calibration.jacobians)


def _corner_rows(rows_of_view: dict[str, Any], views: list[View]) -> np.ndarray:
    """The all-images calibration's corner rows of these views, in their order."""
    bounds = np.array([rows_of_view[v.name][1:] for v in views]).reshape(-1, 2)
    sizes = bounds[:, 1] - bounds[:, 0]
    # each view's first row repeated over its corners, plus the corner's place within the view
    rows: np.ndarray = (np.repeat(bounds[:, 0] - np.concatenate([[0], np.cumsum(sizes)[:-1]]), sizes)
                        + np.arange(sizes.sum()))
    return rows


def _add_group_intervals(stats: list[dict[str, Any]], raw: ImageSums, noise: ImageSums, weights: np.ndarray) -> None:
    """Image-bootstrap 95% intervals of each group's sigma_px (per axis, eq. 9, ddof 0) and of
    its pooled noise sigma (what sigma(range) is fitted to); None for one-image groups.
    weights: (B, M) image-resample counts (resample_counts)."""
    n_boot = len(weights)
    m_img = raw.images_per_group()
    per_axis = [studentized_group_ci95(raw, weights, ax, ddof=0) for ax in ("_u", "_v")]
    pooled = studentized_group_ci95(noise, weights, "")
    method = f"image bootstrap, {n_boot} resamples within sessions, {GROUP_CI95_KIND}"
    for j, s in enumerate(stats):
        ok = m_img[j] >= 2
        s["sigma_ci95_px"] = [[float(c[0, j]), float(c[1, j])] for c in per_axis] if ok else None
        s["noise_sigma_pooled_ci95_px"] = [float(pooled[0, j]), float(pooled[1, j])] if ok else None
        s["sigma_ci95_method"] = method


def _check_sessions(sessions: list[SessionInput], images: list[ImageInput]) -> dict[str, int]:
    labels = [s.label for s in sessions]
    duplicated = [label for label, count in Counter(labels).items() if count > 1]
    if duplicated:
        raise ValueError(f"session labels must be unique; repeated: {', '.join(duplicated)}")
    index = {label: i for i, label in enumerate(labels)}
    unknown = sorted({img.session for img in images} - set(index))
    if unknown:
        raise ValueError(f"images refer to unknown session(s): {', '.join(unknown)}")
    names = [img.name for img in images]
    repeated = [n for n, c in Counter(names).items() if c > 1]
    if repeated:
        raise ValueError(f"image names must be unique in an analysis; repeated: {', '.join(repeated[:5])}")
    return index


def _select_images(images: list[ImageInput],
                   options: AnalysisOptions) -> tuple[list[dict[str, Any]], list[ImageInput]]:
    """One row per image with why it is (not) used; the used images share one image size."""
    unknown_excludes = set(options.exclude) - {img.name for img in images}
    if unknown_excludes:
        raise ValueError(f"cannot exclude unknown image(s): {', '.join(sorted(unknown_excludes))}")
    # (a found detection has its image size)
    sizes = Counter(tuple(cast("tuple[int, int]", img.detection.image_size_px)) for img in images
                    if img.detection.found and img.name not in options.exclude)
    common_size = sizes.most_common(1)[0][0] if sizes else None
    rows: list[dict[str, Any]] = []
    used: list[ImageInput] = []
    for img in images:
        det = img.detection
        size = cast("tuple[int, int]", det.image_size_px)   # None only when not found
        row: dict[str, Any] = {"name": img.name, "session": img.session, "found": bool(det.found), "reason": det.reason,
               "used": False, "excluded": img.name in options.exclude, "detector": det.detector,
               "n_corners": int(len(det.ids)) if det.found else 0, "rms_px": None, "range_m": None,
               "n_outliers": 0, "image_size_px": list(det.image_size_px) if det.image_size_px else None}
        if row["excluded"]:
            row["reason"] = "excluded by the user"
        elif not det.found:
            pass
        elif tuple(size) != common_size:
            w, h = size
            assert common_size is not None   # the found images' most common size
            row["reason"] = (f"image size {w}x{h} differs from the other images' {common_size[0]}x{common_size[1]}; "
                             "one analysis calibrates one camera at one resolution")
        elif len(det.ids) < 6:
            row["reason"] = f"only {len(det.ids)} corners found (need at least 6)"
        else:
            row["used"] = True
            used.append(img)
        if not row["used"]:
            row["phrase"] = PHRASES["excluded"] if row["excluded"] else failure_phrase(row["reason"])
        rows.append(row)
    return rows, used


def _too_few_images_message(rows: list[dict[str, Any]], n_used: int) -> str:
    reasons = Counter(r["reason"] for r in rows if not r["used"] and r["reason"])
    detail = "; ".join(f"{count} x {reason}" for reason, count in reasons.most_common(3))
    return (f"only {n_used} usable image{'' if n_used == 1 else 's'} (need at least {MIN_IMAGES})"
            + (f": {detail}" if detail else "") + ". Add images that show the whole board from several angles.")


def _fill_image_rows(rows: list[dict[str, Any]], used: list[ImageInput], calibration: CalibrationResult,
                     corners: CornerResiduals, outlier: np.ndarray) -> None:
    by_name = {r["name"]: r for r in rows}
    # per image sums in one pass (bincount), not one mask over all corners per image (quadratic)
    m = len(used)
    n = np.maximum(np.bincount(corners.view_index, minlength=m), 1)
    mean_range = np.bincount(corners.view_index, weights=corners.range_m, minlength=m) / n
    n_outliers = np.bincount(corners.view_index, weights=np.asarray(outlier, dtype=float), minlength=m)
    for view_index, img in enumerate(used):
        row = by_name[img.name]
        row["rms_px"] = float(calibration.per_view_rms_px[view_index])
        row["range_m"] = float(mean_range[view_index])
        row["n_outliers"] = int(n_outliers[view_index])
        # the board's pose (board frame -> camera frame, metres): the dashboard's extrinsics view
        row["T_cam_board"] = np.round(np.asarray(calibration.T_cam_board[view_index], float)[:3], 6).tolist()


def _fit_source(choice: str, sessions: list[SessionInput], tagged: list[Group]) -> str:
    n_tagged = sum(1 for g in tagged if g.range_m is not None)
    if choice == "auto":
        return "tag" if n_tagged >= 2 else "measured"
    if choice == "tag" and n_tagged < 1:
        raise ValueError("fit_groups='tag' needs sessions tagged with a range (e.g. 60-90cm)")
    return choice


def _strip_plot_data(stats: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in stats.items() if k not in ("qq", "hist", "scatter")}


def _session_dict(s: SessionInput) -> dict[str, Any]:
    return {"label": s.label, "range_m": list(s.range_m) if s.range_m else None}


def _corner_columns(corners: CornerResiduals, outlier: np.ndarray, used: list[ImageInput],
                    rows: list[dict[str, Any]]) -> dict[str, Any]:
    row_of_used = {name: i for i, name in enumerate(r["name"] for r in rows)}
    image_index = np.array([row_of_used[used[v].name] for v in range(len(used))])[corners.view_index]

    def r6(a: np.ndarray) -> list[float]:   # micro-pixel precision is plenty
        return [round(float(x), 6) for x in a]

    return {
        "image": image_index.tolist(), "id": corners.corner_id.tolist(),
        "u_px": r6(corners.observed_px[:, 0]), "v_px": r6(corners.observed_px[:, 1]),
        "du_px": r6(corners.residual_px[:, 0]), "dv_px": r6(corners.residual_px[:, 1]),
        "x_m": r6(corners.points_cam_m[:, 0]), "y_m": r6(corners.points_cam_m[:, 1]),
        "z_m": r6(corners.points_cam_m[:, 2]), "range_m": r6(corners.range_m),
        "outlier": [bool(x) for x in outlier],
        **covariance_columns([img.detection for img in used]),   # each corner's 2x2 covariance, px^2
    }


def _chi2_ppf(q: float, dof: int) -> float:
    return float(2.0 * gammaincinv(dof / 2, q))


def _range_plot(stats: list[dict[str, Any]], sigmas: list[GroupSigma | None], fit_source: str,
                range_model: RangeModel, model_dict: dict[str, Any]) -> dict[str, Any]:
    """model_dict: range_model.to_dict(), as the sensor model already holds it.

    Every curve is sampled here, by the RangeModel itself, so a plot (dashboard or report) only
    draws numbers and never re-implements a form."""
    points = []
    for s, g in zip(stats, sigmas):
        if g is None:   # a group of one corner: no sigma
            continue
        # 95% interval of a Gaussian sigma estimate with 2(n - 1) degrees of freedom (u and v pooled)
        dof = max(2 * (g.n - 1), 1)
        boot = s.get("noise_sigma_pooled_ci95_px")   # the image bootstrap, when the group has >= 2 images
        points.append({"label": g.label, "source": s["source"], "range_m": g.range_m, "n": g.n,
                       "sigma_px": g.sigma_px, "sigma_u_px": g.sigma_u_px, "sigma_v_px": g.sigma_v_px,
                       "sigma_lo": boot[0] if boot else g.sigma_px * math.sqrt(dof / _chi2_ppf(0.975, dof)),
                       "sigma_hi": boot[1] if boot else g.sigma_px * math.sqrt(dof / _chi2_ppf(0.025, dof)),
                       "sigma_ci95_method": s["sigma_ci95_method"] if boot else "chi2, corners independent",
                       "used_in_fit": s["source"] == fit_source})
    lo_m, hi_m = range_model.valid_range_m
    grid = np.linspace(lo_m, hi_m, 50) if hi_m > lo_m else np.array([lo_m])
    band_lo, band_hi = range_model.band95(grid)
    at = np.array(sorted({lo_m, (lo_m + hi_m) / 2, hi_m}))
    return {
        "points": points,
        "line": {"range_m": grid.tolist(), "sigma_px": np.asarray(range_model.sigma_px(grid)).tolist(),
                 "lo": np.asarray(band_lo).tolist(), "hi": np.asarray(band_hi).tolist()},
        "curves": _fit_curves(range_model, grid),
        # R(r) at the edges and the middle of the valid range, for the dashboard's table
        "samples": {"range_m": at.tolist(), "sigma_px": np.asarray(range_model.sigma_px(at)).tolist(),
                    "R_px2": range_model.R_px2(at).tolist()},
        "alternatives": model_dict.get("alternatives", []),
        "form": range_model.form,
        "formula": model_dict.get("formula"),
    }


def _fit_curves(range_model: RangeModel, grid: np.ndarray) -> list[dict[str, Any]]:
    """sigma(r) and the 95% band of the chosen fit (first) and of every fitted alternative on grid,
    each evaluated as a RangeModel of that form would be (same valid range, clamp and floor), so an
    alternative's curve is what choosing it would put in the model file."""
    from dataclasses import replace

    fitted = {a["form"]: a for a in range_model.alternatives if "skipped" not in a and a.get("params")}
    forms = [range_model.form] + [f for f in fitted if f != range_model.form]
    curves = []
    for form in forms:
        alt = fitted.get(form, {})
        model = range_model if form == range_model.form else replace(
            range_model, form=form, params=alt["params"], cov=alt.get("cov"),
            ci_quantile=alt.get("ci_quantile", range_model.ci_quantile), per_axis=None)
        lo, hi = model.band95(grid)
        # labelled by QAIC, by which the forms are ranked (plain AIC where there is no QAIC)
        delta, name = (alt["delta_qaic"], "ΔQAIC") if alt.get("delta_qaic") is not None else (alt.get("delta_aic"), "ΔAIC")
        curves.append({"form": form, "chosen": form == range_model.form,
                       "label": form if delta is None else f"{form} ({name} {delta:.1f})",
                       "formula": alt.get("formula"), "aic": alt.get("aic"), "delta_aic": alt.get("delta_aic"),
                       "delta_qaic": alt.get("delta_qaic"),
                       "range_m": grid.tolist(), "sigma_px": np.asarray(model.sigma_px(grid)).tolist(),
                       "band95_lo": np.asarray(lo).tolist(), "band95_hi": np.asarray(hi).tolist()})
    return curves
