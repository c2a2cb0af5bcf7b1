"""The exported sensor model: the calibrated camera h(x) plus the noise model v ~ N(0, R(range)).

The document (schema "camsensor.sensor_model/1", docs/sensor-model.md) is JSON-safe;
`SensorModel` is the object a SLAM user loads back with `camsensor.load_model(path)`.
"""

from __future__ import annotations

import copy
import json
import warnings
from dataclasses import dataclass
from datetime import datetime, UTC
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._version import __version__
from .camera import Camera
from .detector_noise_model import DetectorNoise
from .observation_model import terms_multiplier
from .range_model import RangeModel
from .residuals import corner_range_m

if TYPE_CHECKING:
    from .calibration import CalibrationResult
    from .options import AnalysisOptions
from .sensor_model_schema import (CAMERA_FRAME, OPENCV_DISTORTION_ORDER, PIXEL_CONVENTION, RANGE_FORM_EXPRESSIONS,
                                  range_form_evaluation)

__all__ = [
    "SensorModel", "SensorModelWarning", "build_sensor_model", "export_model", "export_support", "load_model",
]

SCHEMA = "camsensor.sensor_model/1"


def _range_model_section(range_model: RangeModel) -> dict[str, Any]:
    """range_model.to_dict() with, as data, how to evaluate it (`evaluation`; alternatives get
    their `expression`)."""
    d = copy.deepcopy(range_model.to_dict())
    d["evaluation"] = range_form_evaluation(d["form"])
    for alt in d.get("alternatives", []):
        if "skipped" not in alt and alt.get("form") in RANGE_FORM_EXPRESSIONS:
            alt["expression"] = RANGE_FORM_EXPRESSIONS[alt["form"]][0]
    for axis in (d.get("per_axis") or {}).values():
        axis["evaluation"] = range_form_evaluation(axis["form"])
    return d


def build_sensor_model(*, calibration: CalibrationResult, options: AnalysisOptions, images: list[dict[str, Any]],
                       groups: list[dict[str, Any]], range_model: RangeModel, inputs: dict[str, Any],
                       trust: dict[str, Any] | None = None) -> dict[str, Any]:
    """Assemble the sensor-model document from the pipeline's stage outputs.

    trust: trust.py's model keys: calibration.systematic_fraction; the told precision (camera.std
    and camera.covariance, with the per-corner ones beside them); top-level validation,
    projection_uncertainty, model_error and the verdict `trust`; and "colour_offset"
    (colour_offset.py), added as calibration.colour_offset."""
    camera = calibration.camera
    names = list(camera.param_names)
    trust = trust or {}
    per_corner_std = {name: float(calibration.params_std[name]) for name in names}
    precision = trust.get("precision") or {}
    told_std = {name: float(precision[name]["std"]) if name in precision else per_corner_std[name] for name in names}
    told_cov = trust.get("told_cov")
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "pixel_convention": PIXEL_CONVENTION,
        "camera_frame": CAMERA_FRAME,
        "camera": {
            **camera.to_dict(),
            # the told precision: the per-corner std, or the image-clustered one where that is significantly larger
            "std": told_std,
            "std_per_corner": per_corner_std,
            "covariance": {"names": names, "matrix": np.asarray(
                calibration.params_cov if told_cov is None else told_cov).tolist()},
            "covariance_per_corner": {"names": names, "matrix": np.asarray(calibration.params_cov).tolist()},
            "projection": {
                "function": "cv::fisheye::projectPoints" if camera.model == "fisheye" else "cv::projectPoints",
                "opencv_distortion_order": list(OPENCV_DISTORTION_ORDER[camera.model]),
            },
        },
        "calibration": {
            "rms_px": float(calibration.rms_px),
            "sigma0_px": float(calibration.sigma0_px),
            "n_images_used": sum(1 for r in images if r["used"]),
            "n_images_rejected": sum(1 for r in images if not r["used"]),
            "fix_aspect_ratio": bool(options.fix_aspect_ratio),
            "fixed": list(getattr(calibration, "fixed", ())),
            "converged": bool(calibration.converged),
            "iterations": int(calibration.iterations),
            "stop_reason": str(calibration.message or ""),
            **({"board_warp_mm": calibration.board_warp_mm} if getattr(calibration, "board_warp_mm", None) else {}),
            "images": [{k: r[k] for k in ("name", "session", "found", "reason", "rms_px", "range_m", "used")}
                       for r in images],
        },
        "groups": groups,
        "range_model": _range_model_section(range_model),
        "range_definition": options.range_kind,
        "provenance": {
            "software_version": __version__,
            "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "inputs": {**inputs, "options": options.to_dict()},
        },
    }
    if trust:
        doc["calibration"]["systematic_fraction"] = trust.get("systematic_fraction")
        if "colour_offset" in trust:
            doc["calibration"]["colour_offset"] = trust["colour_offset"]
        if precision:
            doc["camera"]["precision"] = precision
        for key in ("trust", "validation", "projection_uncertainty", "model_error"):
            if key in trust:
                doc[key] = trust[key]
    return doc


class SensorModelWarning(UserWarning):
    """A sensor model whose own verdict is "poor": R misleads a filter until it is fixed."""


@dataclass
class SensorModel:
    """A loaded sensor model: `project` is h(x) (eq. 4), `R` the noise covariance (eq. 21), and
    `trust` the verdict the file carries."""

    camera: Camera
    range_model: RangeModel
    range_definition: str
    document: dict[str, Any]
    detector_noise: DetectorNoise | None = None   # the front-end features' noise, when measured

    def project(self, points_cam_m: npt.ArrayLike) -> np.ndarray:
        """The observation model h(x): camera-frame points to pixels.

        Parameters
        ----------
        points_cam_m : array_like, (N, 3) or (3,)
            Points in the camera frame, metres (z along the optical axis).

        Returns
        -------
        numpy.ndarray, (N, 2)
            Pixels (0, 0 = the centre of the top-left pixel), through the calibrated lens model.

        References
        ----------
        .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
           Robot Vision (CRV), 2007, eq. 4.
        """
        return self.camera.project(np.atleast_2d(np.asarray(points_cam_m, dtype=float)))

    def sigma_px(self, range_m: npt.ArrayLike, tilt_rad: npt.ArrayLike | None = None,
                 radius_px: npt.ArrayLike | None = None) -> np.ndarray:
        """Per-axis pixel noise sigma at a range, optionally per observation.

        Parameters
        ----------
        range_m : float or array_like
            Range in metres, as `range_definition` says (euclidean or depth).
        tilt_rad, radius_px : float or array_like, optional
            The angle between the ray and the board's normal, and the distance from the principal
            point in px: R per observation, with the file's kept tilt and radius terms and their
            own sigma(r) (range_model.terms, observation_model.py). A term left out, or whose
            variable is not given, counts as 1.

        Returns
        -------
        float or numpy.ndarray
            sigma in px, the shape of the broadcast inputs.

        References
        ----------
        .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
           Robot Vision (CRV), 2007, eq. 20-21 (sigma linear in the range);
           docs/sensor-model.md for the forms and the per-observation terms.
        """
        terms = self.document.get("range_model", {}).get("terms") or {}
        if (tilt_rad is None and radius_px is None) or not terms.get("range_model"):
            return self.range_model.sigma_px(range_m)
        joint = RangeModel.from_dict(terms["range_model"])
        cam = self.camera
        m = terms_multiplier(terms, tilt_rad=tilt_rad, radius_px=radius_px, cx=cam.cx, cy=cam.cy,
                             f_px=float(np.sqrt(cam.fx * cam.fy)))
        sigma_px: np.ndarray = np.maximum(joint.sigma_px(range_m) * m, joint.floor_px)
        return sigma_px

    def R(self, range_m: npt.ArrayLike, tilt_rad: npt.ArrayLike | None = None,
          radius_px: npt.ArrayLike | None = None) -> np.ndarray:
        """The measurement-noise covariance R at a range.

        Parameters
        ----------
        range_m : float or array_like
            Range in metres, as `range_definition` says.
        tilt_rad, radius_px : float or array_like, optional
            As in `sigma_px` (R per observation).

        Returns
        -------
        numpy.ndarray
            R in px^2: (2, 2) for a scalar range, (..., 2, 2) for arrays; diag(sigma^2, sigma^2).

        References
        ----------
        .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
           Robot Vision (CRV), 2007, eq. 21.
        """
        if tilt_rad is None and radius_px is None:
            return self.range_model.R_px2(range_m)
        s = np.asarray(self.sigma_px(range_m, tilt_rad, radius_px), dtype=float)
        out = np.zeros(s.shape + (2, 2))
        out[..., 0, 0] = out[..., 1, 1] = s * s
        return out

    def R_for_point(self, point_cam_m: npt.ArrayLike) -> np.ndarray:
        """R for a camera-frame point, its range taken as this model's range definition says.

        Parameters
        ----------
        point_cam_m : array_like, (3,) or (N, 3)
            The point in the camera frame, metres.

        Returns
        -------
        numpy.ndarray
            R in px^2, (2, 2) or (N, 2, 2).

        References
        ----------
        .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
           Robot Vision (CRV), 2007, eq. 21.
        """
        kind = "depth" if self.range_definition == "depth" else "euclidean"   # anything else: euclidean
        return self.R(corner_range_m(np.asarray(point_cam_m, dtype=float), kind))

    def detector_sigma_px(self, detector: str, range_m: float, level: int | None = None) -> float:
        """Per-axis noise sigma of a SLAM front end's features, when the model measured them.

        Parameters
        ----------
        detector : {"orb", "fast", "klt", "sift"}
            The front end's feature detector.
        range_m : float
            Range in metres.
        level : int, optional
            ORB's pyramid level (sigma grows with the level's scale).

        Returns
        -------
        float
            sigma in px (per axis).

        Raises
        ------
        ValueError
            When the model does not carry that detector (`camsensor analyze --detector-noise`).

        References
        ----------
        .. [1] Mur-Artal, R. and Tardos, J. D., "ORB-SLAM2: an open-source SLAM system for
           monocular, stereo and RGB-D cameras", IEEE Transactions on Robotics 33(5), 2017 (the
           per-level scale of ORB's noise); docs/estimators.md for how each detector is measured.
        """
        if self.detector_noise is None:
            raise ValueError("this model carries no detector noise (camsensor analyze --detector-noise orb,klt)")
        return self.detector_noise.sigma_px(detector, range_m, level)

    @property
    def valid_range_m(self) -> tuple[float, float]:
        lo, hi = self.range_model.valid_range_m
        return (lo, hi)

    @property
    def trust(self) -> dict[str, Any] | None:
        """The verdict the file carries: {"verdict": "ok" | "caution" | "poor", "reasons", "next_step",
        "warnings", "notes"}; None for files written before it existed."""
        return self.document.get("trust")

    def to_dict(self) -> dict[str, Any]:
        return self.document


def _export_hint(path: Path) -> str:
    """For a file that is one of the YAML exports (they all start with a '#' or '%YAML' line): what
    load_model reads instead."""
    with open(path, "rb") as f:
        head = f.read(64).lstrip()
    if not head.startswith((b"#", b"%YAML")):
        return ""
    return ("; it looks like one of the ROS, OpenCV, ORB-SLAM3, Kalibr or mrcal exports: load_model reads "
            "camsensor's JSON sensor model (`camsensor analyze --out model.json`, or the JSON download)")


def load_model(source: str | Path | dict[str, Any]) -> SensorModel:
    """Load a sensor model: h(x) (`project`) and the noise R(range) (`R`, `sigma_px`).

    Parameters
    ----------
    source : str, pathlib.Path or dict
        A path to a sensor-model JSON file (as exported by the app, the CLI or
        `run_analysis`), or the already parsed document.

    Returns
    -------
    SensorModel
        `camera`, `range_model`, `range_definition` ("euclidean" or "depth") and the
        `document`; `project(points_cam_m)` (N, 3) -> (N, 2) px, `sigma_px(range_m)`,
        `R(range_m)` = diag(sigma^2, sigma^2) px^2, `R_for_point(point_cam_m)` and `trust`,
        the file's verdict ({"verdict": "ok" | "caution" | "poor", "reasons", "next_step", ...}).

    Warns
    -----
    SensorModelWarning
        When the file's verdict is "poor", with its reasons and next step.

    Raises
    ------
    ValueError
        If the file is missing or not JSON, the schema is not a camsensor sensor model,
        or the camera or range_model section is missing or malformed.

    References
    ----------
    .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007: the observation h(x) (eq. 4) and the
       noise covariance R(range) (eq. 20-21).
    .. [2] docs/sensor-model.md: the file's fields, and R(range) evaluated without camsensor.

    Examples
    --------
    Usually ``load_model("sensor_model.json")`` or ``load_model(result["sensor_model"])``
    after `run_analysis`; here a minimal document is built by hand (the paper's camera,
    a two-group fit):

    >>> from camsensor.core.camera import Camera
    >>> from camsensor.core.range_model import GroupSigma, fit_range_model
    >>> from camsensor.core.sensor_model import SCHEMA, load_model
    >>> cam = Camera("paper", (640, 480), 1211.787, 1255.521, 341.531, 259.232, {"k1": -0.3664})
    >>> rm = fit_range_model([GroupSigma("near", 0.75, 0.42, None, 500),
    ...                       GroupSigma("far", 1.35, 0.15, None, 500)], form="linear")
    >>> model = load_model({"schema": SCHEMA, "camera": cam.to_dict(), "range_model": rm.to_dict()})
    >>> model.project([[0.0, 0.0, 1.0]]).round(1).tolist()   # the optical axis: the principal point
    [[341.5, 259.2]]
    >>> model.R(1.05).round(4).tolist()                       # halfway: sigma = 0.285 px
    [[0.0812, 0.0], [0.0, 0.0812]]
    >>> load_model({"schema": "something else"})
    Traceback (most recent call last):
    ...
    ValueError: not a camsensor sensor model (schema 'something else', expected 'camsensor.sensor_model/1')
    """
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"no sensor model file at {path}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path} is not valid JSON ({exc.msg} at line {exc.lineno}){_export_hint(path)}") from None
    else:
        doc = source
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"not a camsensor sensor model (schema {found!r}, expected {SCHEMA!r})")
    for key in ("camera", "range_model"):
        if key not in doc:
            raise ValueError(f"sensor model is missing its {key!r} section")
    noise = doc.get("detector_noise")
    model = SensorModel(camera=Camera.from_dict(doc["camera"]), range_model=RangeModel.from_dict(doc["range_model"]),
                        range_definition=doc.get("range_definition", "euclidean"), document=doc,
                        detector_noise=DetectorNoise.from_dict(noise) if noise and noise.get("detectors") else None)
    trust = model.trust or {}
    if trust.get("verdict") == "poor":
        where = f" {source}" if isinstance(source, (str, Path)) else ""
        warnings.warn(f"sensor model{where}: verdict poor: {'; '.join(trust.get('reasons') or [])}. Next step: "
                      f"{trust.get('next_step', '')}", SensorModelWarning, stacklevel=2)
    return model


def export_model(doc: dict[str, Any], fmt: str, *, camera_name: str = "camera", fps: int = 30,
                 working_range_m: float | None = None) -> tuple[str, str | bytes]:
    """The sensor model in one of the formats SLAM systems and calibration tools read.

    Parameters
    ----------
    doc : dict
        A sensor-model document (`run_analysis(...)["sensor_model"]`, or a loaded file).
    fmt : str
        json, ros, opencv, orbslam3, kalibr or mrcal (text), or the estimator formats openvins,
        basalt, kimera and vins (a zip of their files; one by one:
        `camsensor.core.exports.estimator_formats.export_files`).
    camera_name : str, optional
        The ROS camera_name (made a valid ROS name).
    fps : int, optional
        ORB-SLAM3's Camera.fps and Kimera's rate_hz.
    working_range_m : float, optional
        Where an estimator's constant noise key is evaluated (default: the largest sigma over
        the valid range).

    Returns
    -------
    (str, str or bytes)
        The file-name suffix (e.g. "-ros.yaml") and the content.

    Raises
    ------
    ValueError
        With a reason when the format cannot express the camera (see `export_support`).

    References
    ----------
    .. [1] docs/exports.md and docs/estimators.md: each format's keys, where the noise goes in
       each estimator's own configuration, and how each file was read back by its tool.
    """
    from .exports.estimator_formats import export_download

    return export_download(doc, fmt, camera_name=camera_name, fps=fps, working_range_m=working_range_m)


def export_support(doc: dict[str, Any]) -> dict[str, str | None]:
    """{format: None | reason}: whether each export format can express this model."""
    from .exports.estimator_formats import export_support as support

    return support(doc)
