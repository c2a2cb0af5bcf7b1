"""The experiments: `paper-table2` (sec. 2.2, Tables 1-2) and `visual` (a camera's R(range)).

run_experiment(name, config, seeds, progress) is pure: it returns a JSON-safe dict.
Common random numbers: for each seed, SeedSequence(seed).spawn(2) gives one stream for
the world (truth, odometry noise, measurement noise), drawn once and shared by every
setting, and one for the filter (proposal draws, resampling), restarted identically for
every setting. Differences between settings of one seed are therefore due to R alone.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from camsensor.core.slam import statistics as st
from camsensor.core.slam.ekf_slam import run_ekf_slam
from camsensor.core.slam.estimate import SlamEstimate
from camsensor.core.slam.fastslam2 import run_fastslam2
from camsensor.core.slam.filter_config import FilterConfig
from camsensor.core.slam.front_ends import SYSTEM_DEFAULTS, MeasuredNoise
from camsensor.core.slam.metrics import run_metrics
from camsensor.core.slam.sensor_adapter import CameraNoiseModel, builtin_noise_model, noise_model_from_sensor_dict
from camsensor.core.slam.visual_ekf import run_visual_ekf
from camsensor.core.slam.visual_world import VisualConfig, landmark_layout, scaled_world_config, simulate_visual
from camsensor.core.slam.world import WorldConfig, WorldRun, dead_reckoning, simulate_world

__all__ = ["EXPERIMENTS", "run_experiment"]

EXPERIMENTS = ("paper-table2", "visual", "front-ends")
# sigma_range_m, sigma_bearing_deg of the filter's R (the truth is always the accurate one)
PAPER_SETTINGS = {"accurate": (0.1, 1.0), "under": (0.05, 0.5), "over": (0.6, 6.0)}
# Table 2 as printed (accumulated path error over 8225 steps); the column order is not labelled
PAPER_TABLE2_PRINTED_M = [11.141e4, 4.344e4, 9.095e4]
_EXPERIMENT_KEYS = {"filter", "reference_ekf", "diverge_error_m", "n_series_points", "n_path_points"}
_VISUAL_KEYS = {"sensor_model", "visual"}
_FRONT_END_KEYS = _VISUAL_KEYS | {"systems"}

Progress = Callable[[float, str], None] | None


def run_experiment(name: str, config: dict[str, Any] | None = None, seeds: Sequence[int] = tuple(range(20)),
                   progress: Progress = None) -> dict[str, Any]:
    """Run a SLAM experiment over paired seeds (the paper's section 2 study, and its extensions).

    Parameters
    ----------
    name : str
        One of EXPERIMENTS (e.g. "visual", "front-ends").
    config : dict, optional
        Any WorldConfig / FilterConfig field (e.g. n_steps, n_particles, association,
        landmark_stride, estimate), plus filter ("fastslam2" | "ekf"), reference_ekf (bool),
        diverge_error_m, n_series_points, n_path_points; for "visual" also sensor_model (a
        sensor-model dict, or "paper-bands" / "increasing") and visual (VisualConfig fields); for
        "front-ends" sensor_model (a sensor-model dict with a detector_noise section), visual,
        and systems (default: all of front_ends.SYSTEM_DEFAULTS).
    seeds : sequence of int, optional
        The seeds; every configuration runs on the same ones (paired).
    progress : callable, optional
        progress(fraction, message), called as it goes.

    Returns
    -------
    dict
        The JSON-safe experiment document (docs/slam.md): per configuration the errors per seed
        and their paired comparison.

    Raises
    ------
    ValueError
        On unknown names or bad values.

    References
    ----------
    .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007, section 2.2: the sensitivity of SLAM to
       its measurement noise.
    .. [2] Montemerlo, M., Thrun, S., Koller, D. and Wegbreit, B., "FastSLAM 2.0: an improved
       particle filtering algorithm for simultaneous localization and mapping that provably
       converges", IJCAI, 2003.
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("need at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError("seeds must be distinct")
    config = dict(config or {})
    world_fields = {f.name for f in dataclasses.fields(WorldConfig)}
    filter_fields = {f.name for f in dataclasses.fields(FilterConfig)} - {"sigma_range_m", "sigma_bearing_rad"}
    allowed = world_fields | filter_fields | _EXPERIMENT_KEYS | {"visual": _VISUAL_KEYS, "front-ends": _FRONT_END_KEYS}.get(name, set())
    unknown = sorted(set(config) - allowed)
    if unknown:
        raise ValueError(f"unknown config key(s) for {name}: {', '.join(unknown)}")
    try:
        world = WorldConfig(**{k: v for k, v in config.items() if k in world_fields})
        fcfg = FilterConfig(**{k: v for k, v in config.items() if k in filter_fields})
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    world.validate()
    fcfg.validate()
    opts = {"filter": config.get("filter", "fastslam2"), "reference_ekf": bool(config.get("reference_ekf", True)),
            "diverge_error_m": float(config.get("diverge_error_m", 15.0)),
            "n_series_points": int(config.get("n_series_points", 200)),
            "n_path_points": int(config.get("n_path_points", 400))}
    if opts["filter"] not in ("fastslam2", "ekf"):
        raise ValueError("filter must be 'fastslam2' or 'ekf'")
    if name == "paper-table2":
        return _paper_table2(world, fcfg, opts, seeds, progress)
    if name == "front-ends":
        return _front_ends(world, fcfg, opts, config, seeds, progress)
    return _visual(world, fcfg, opts, config, seeds, progress)


def _streams(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    world_ss, filter_ss = np.random.SeedSequence(seed).spawn(2)
    return world_ss, filter_ss


# ---------------------------------------------------------------------------- paper-table2

def _paper_table2(world: WorldConfig, fcfg: FilterConfig, opts: dict[str, Any], seeds: list[int],
                  progress: Progress) -> dict[str, Any]:
    settings = {k: dataclasses.replace(fcfg, sigma_range_m=r, sigma_bearing_rad=math.radians(b))
                for k, (r, b) in PAPER_SETTINGS.items()}
    filters = [opts["filter"]] + (["ekf"] if opts["reference_ekf"] and opts["filter"] != "ekf" else [])
    cost = {"fastslam2": 1.0, "ekf": 0.25}
    total = len(seeds) * len(settings) * sum(cost[f] for f in filters)
    done = 0.0
    trials: dict[str, dict[str, list[dict[str, Any]]]] = {f: {s: [] for s in settings} for f in filters}
    for i, seed in enumerate(seeds):
        world_ss, filter_ss = _streams(seed)
        run = simulate_world(world, np.random.default_rng(world_ss))
        dr = dead_reckoning(run, world)
        seen = np.unique(np.concatenate(run.obs_ids)) if run.obs_ids else np.array([], int)
        first_obs = int(run.obs_step[0]) if len(run.obs_step) else run.n_steps
        for f in filters:
            for sname, scfg in settings.items():
                if progress:
                    progress(done / total, f"seed {i + 1}/{len(seeds)} {sname} ({f}) {100 * done / total:.0f}%")
                if f == "fastslam2":
                    est = run_fastslam2(run, world, scfg, np.random.default_rng(filter_ss))
                else:
                    est = run_ekf_slam(run, world, scfg)
                m, series = run_metrics(run.true_pose, est, scfg.estimate, run.landmarks_m, seen, first_obs,
                                        opts["diverge_error_m"], dr)
                trials[f][sname].append(_trial(seed, m, series, run, est, scfg.estimate, opts))
                done += cost[f]
    if progress:
        progress(1.0, "done")
    primary = opts["filter"]
    result = {
        "experiment": "paper-table2",
        "filter": primary,
        "estimate_scored": fcfg.estimate,
        "seeds": seeds,
        "config": {"world": _jsonable(dataclasses.asdict(world)), "filter": _jsonable(dataclasses.asdict(fcfg)),
                   "options": opts, "settings_R": {k: {"sigma_range_m": r, "sigma_bearing_deg": b}
                                                   for k, (r, b) in PAPER_SETTINGS.items()},
                   "true_R": {"sigma_range_m": world.sigma_range_m,
                              "sigma_bearing_deg": math.degrees(world.sigma_bearing_rad)},
                   "n_steps_run": int(trials[primary]["accurate"][0]["n_steps"])},
        **_aggregate(trials[primary], "accurate", landmarks_true=world.landmarks(), opts=opts),
        "paper_table2_printed_m": {"values": PAPER_TABLE2_PRINTED_M, "steps": 8225,
                                   "note": "column order not labelled; the figures' order is under, accurate, over"},
    }
    if "ekf" in trials and primary != "ekf":
        ref = _aggregate(trials["ekf"], "accurate", landmarks_true=world.landmarks(), opts=opts)
        result["reference_ekf"] = {"settings": ref["settings"], "paired_differences": ref["paired_differences"]}
    return result


# ---------------------------------------------------------------------------- visual

def _visual_world(model: CameraNoiseModel, config: dict[str, Any], world_base: WorldConfig, fcfg: FilterConfig
                  ) -> tuple[VisualConfig, WorldConfig, np.ndarray, float, np.ndarray]:
    """(VisualConfig, the scaled world, landmarks, stereo baseline, Q) of a camera experiment."""
    vdict = config.get("visual") or {}
    if not isinstance(vdict, dict):
        raise ValueError("visual must be an object of VisualConfig fields")
    try:
        vcfg = VisualConfig(**{"n_steps": world_base.n_steps, **vdict})
    except TypeError as exc:
        raise ValueError(f"visual: {exc}") from None
    world = scaled_world_config(model, vcfg, world_base)
    return vcfg, world, landmark_layout(world, vcfg), vcfg.baseline_fraction * world.max_range_m, fcfg.Q(world.Q)


def _camera_head(name: str, seeds: list[int]) -> dict[str, Any]:
    return {"experiment": name, "filter": "ekf-stereo-pixels", "estimate_scored": "mean", "seeds": seeds}


def _world_keys(world: WorldConfig, vcfg: VisualConfig, model: CameraNoiseModel, baseline_m: float,
                landmarks: np.ndarray) -> dict[str, Any]:
    return {"world": _jsonable(dataclasses.asdict(world)), "visual": _jsonable(dataclasses.asdict(vcfg)),
            "sensor_model": model.to_dict(), "baseline_m": baseline_m, "n_landmarks": len(landmarks)}


def _visual(world_base: WorldConfig, fcfg: FilterConfig, opts: dict[str, Any], config: dict[str, Any],
            seeds: list[int], progress: Progress) -> dict[str, Any]:
    model = _noise_model(config.get("sensor_model", "paper-bands"))
    vcfg, world, landmarks, baseline_m, Q = _visual_world(model, config, world_base, fcfg)
    # the constant a user would get by pooling residuals at the ranges this run observes:
    # RMS of sigma(range) over the noise-free route's observations (seed-independent)
    unit_noise = dataclasses.replace(model, form="constant", a_px_per_m=0.0, b_px=1.0, range_model=None)
    ref_run = simulate_visual(world, landmarks, unit_noise, baseline_m, np.random.default_rng(0))
    ranges = np.concatenate(ref_run.obs_range_m)
    sigma_const = float(np.sqrt(np.mean(model.sigma_px(ranges) ** 2)))
    settings = {
        "range_aware": (model.sigma_px, "sigma_px(predicted range) from the sensor model"),
        "constant_mean": (_const(sigma_const), f"constant {sigma_const:.4f} px (RMS of sigma over observed ranges)"),
        "under": (_const(vcfg.under_factor * sigma_const), f"constant {vcfg.under_factor} x mean"),
        "over": (_const(vcfg.over_factor * sigma_const), f"constant {vcfg.over_factor} x mean"),
    }
    lo, hi = model.valid_range_m
    bins = np.linspace(lo, hi, 5)
    bins[0], bins[-1] = 0.0, np.inf
    trials: dict[str, list[dict[str, Any]]] = {s: [] for s in settings}
    total, done = len(seeds) * len(settings), 0
    for i, seed in enumerate(seeds):
        world_ss, _ = _streams(seed)
        run = simulate_visual(world, landmarks, model, baseline_m, np.random.default_rng(world_ss))
        dr = dead_reckoning(run, world)
        seen = np.unique(np.concatenate(run.obs_ids)) if run.obs_ids else np.array([], int)
        first_obs = int(run.obs_step[0]) if len(run.obs_step) else run.n_steps
        for sname, (sigma_fn, _) in settings.items():
            if progress:
                progress(done / total, f"seed {i + 1}/{len(seeds)} {sname} {100 * done / total:.0f}%")
            est, nis, r_hat = run_visual_ekf(run, world, model, baseline_m, sigma_fn, Q)
            m, series = run_metrics(run.true_pose, est, "mean", landmarks, seen, first_obs,
                                    opts["diverge_error_m"] * world.max_range_m / 30.0, dr)
            m["nis"] = float(np.mean(nis)) if len(nis) else float("nan")
            which = np.digitize(r_hat, bins) - 1
            for b in range(4):
                sel = which == b
                m[f"nis_band{b}"] = float(np.mean(nis[sel])) if sel.any() else float("nan")
            trials[sname].append(_trial(seed, m, series, run, est, "mean", opts))
            done += 1
    if progress:
        progress(1.0, "done")
    agg = _aggregate(trials, "range_aware", landmarks_true=landmarks, opts=opts)
    return {
        **_camera_head("visual", seeds),
        "config": {**_world_keys(world, vcfg, model, baseline_m, landmarks),
                   "sigma_constant_mean_px": sigma_const,
                   "settings_R": {k: d for k, (_, d) in settings.items()},
                   # the outer bands hold every range beyond the inner edges, clamped ones included
                   "nis_bands_m": [[float(0.0 if b == 0 else bins[b]),
                                    float(max(np.max(ranges), bins[3]) if b == 3 else bins[b + 1])]
                                   for b in range(4)],
                   "observed_range_quantiles_m": np.quantile(ranges, [0, 0.25, 0.5, 0.75, 1]).tolist(),
                   "n_steps_run": int(trials["range_aware"][0]["n_steps"]), "options": opts},
        **agg,
    }


# ---------------------------------------------------------------------------- front-ends

def _front_ends(world_base: WorldConfig, fcfg: FilterConfig, opts: dict[str, Any], config: dict[str, Any],
                seeds: list[int], progress: Progress) -> dict[str, Any]:
    """Per front end (front_ends.SYSTEM_DEFAULTS): the truth's pixel noise is the measured noise of
    the feature it tracks (per range band; ORB per level too, each observation's level drawn
    from the measured level frequencies of its band); the EKF runs once with that measured R
    ("measured", the reference) and once with each system's default R, on the same world run."""
    doc = config.get("sensor_model")
    if not isinstance(doc, dict) or not (doc.get("detector_noise") or {}).get("detectors"):
        raise ValueError("front-ends needs a sensor model with a detector_noise section "
                         "(camsensor analyze --detector-noise orb,klt --out model.json)")
    measured = MeasuredNoise(doc["detector_noise"])
    systems = list(config.get("systems") or SYSTEM_DEFAULTS)
    unknown = [x for x in systems if x not in SYSTEM_DEFAULTS]
    if unknown:
        raise ValueError(f"unknown system {unknown[0]!r}: use {', '.join(SYSTEM_DEFAULTS)}")
    detectors = sorted({SYSTEM_DEFAULTS[x][0] for x in systems})
    missing = [d for d in detectors if d not in measured.model.detectors]
    if missing:
        raise ValueError(f"the sensor model carries no {missing[0]} noise: measure it with "
                         f"camsensor analyze --detector-noise {','.join(detectors)}")
    model = noise_model_from_sensor_dict(doc)
    vcfg, world, landmarks, baseline_m, Q = _visual_world(model, config, world_base, fcfg)
    groups = {d: ["measured"] + [x for x in systems if SYSTEM_DEFAULTS[x][0] == d] for d in detectors}
    total, done = len(seeds) * sum(len(g) for g in groups.values()), 0
    trials: dict[str, dict[str, list[dict[str, Any]]]] = {d: {s: [] for s in g} for d, g in groups.items()}
    bands = measured.edges
    for i, seed in enumerate(seeds):
        world_ss, _ = _streams(seed)
        for det in detectors:
            level_rng = np.random.default_rng([seed, 3])       # the observations' ORB levels, per seed
            levels: list[np.ndarray] = []

            def truth_noise(j: int, ids: np.ndarray, r: np.ndarray, det: str = det, levels: list[np.ndarray] = levels,
                            level_rng: np.random.Generator = level_rng) -> np.ndarray:
                levels.append(measured.draw_levels(det, r, level_rng))
                return measured.sigma_px(det, r, levels[-1])

            run = simulate_visual(world, landmarks, model, baseline_m, np.random.default_rng(world_ss), truth_noise)
            dr = dead_reckoning(run, world)
            seen = np.unique(np.concatenate(run.obs_ids)) if run.obs_ids else np.array([], int)
            first_obs = int(run.obs_step[0]) if len(run.obs_step) else run.n_steps
            for sname in groups[det]:
                if progress:
                    progress(done / total, f"seed {i + 1}/{len(seeds)} {det} {sname} {100 * done / total:.0f}%")
                if sname == "measured":
                    sigma = lambda j, rows, r, det=det, levels=levels: measured.sigma_px(det, r, levels[j][rows])  # noqa: E731
                else:
                    default = SYSTEM_DEFAULTS[sname][2]
                    sigma = lambda j, rows, r, default=default, levels=levels: default(model.fx, levels[j][rows])  # noqa: E731
                est, nis, r_hat = run_visual_ekf(run, world, model, baseline_m, None, Q, sigma_px_of_obs=sigma)
                m, series = run_metrics(run.true_pose, est, "mean", landmarks, seen, first_obs,
                                        opts["diverge_error_m"] * world.max_range_m / 30.0, dr)
                m["nis"] = float(np.mean(nis)) if len(nis) else float("nan")
                which = measured.band(r_hat)
                for b in range(len(bands) - 1):
                    sel = which == b
                    m[f"nis_band{b}"] = float(np.mean(nis[sel])) if sel.any() else float("nan")
                trials[det][sname].append(_trial(seed, m, series, run, est, "mean", opts))
                done += 1
    if progress:
        progress(1.0, "done")
    return {
        **_camera_head("front-ends", seeds),
        "config": {**_world_keys(world, vcfg, model, baseline_m, landmarks),
                   "band_edges_m": bands.tolist(), "options": opts,
                   "n_steps_run": int(next(iter(trials[detectors[0]].values()))[0]["n_steps"]),
                   "systems": {x: {"detector": SYSTEM_DEFAULTS[x][0], "default_R": SYSTEM_DEFAULTS[x][1]}
                               for x in systems}},
        "detectors": {det: _aggregate(trials[det], "measured", landmarks_true=landmarks, opts=opts)
                      for det in detectors},
    }


def _const(sigma_px: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda r: np.full(np.shape(r), sigma_px)


def _noise_model(spec: CameraNoiseModel | str | dict[str, Any]) -> CameraNoiseModel:
    if isinstance(spec, CameraNoiseModel):
        return spec
    if isinstance(spec, str):
        return builtin_noise_model(spec)
    return noise_model_from_sensor_dict(spec)


# ---------------------------------------------------------------------------- aggregation

def _subsample(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, max(2, min(k, n))).round().astype(int))


def _trial(seed: int, metrics: dict[str, float], series: dict[str, np.ndarray], run: WorldRun, est: SlamEstimate,
           which: str, opts: dict[str, Any]) -> dict[str, Any]:
    n = len(run.true_pose)
    ts = _subsample(n, opts["n_series_points"])
    tp = _subsample(n, opts["n_path_points"])
    lm = est.landmarks(which)
    return {
        "seed": seed, "n_steps": n - 1, "metrics": metrics,
        "series_steps": ts, "position_error_m": series["position_error_m"][ts], "nees": series["nees"][ts],
        "true_path_m": run.true_pose[tp, :2], "est_path_m": est.pose(which)[tp, :2],
        "landmarks_est_m": lm[est.landmark_valid],
    }


def _aggregate(trials: dict[str, Any], reference: str, landmarks_true: np.ndarray, opts: dict[str, Any]) -> dict[str, Any]:
    names = list(trials)
    n_seeds = len(trials[reference])
    metric_names = list(trials[reference][0]["metrics"])
    per_seed = {s: {m: [t["metrics"][m] for t in trials[s]] for m in metric_names} for s in names}
    settings: dict[str, dict[str, Any]] = {
        s: {"metrics": {m: st.summarize_metric(m, per_seed[s][m]) for m in metric_names}, "per_seed": per_seed[s]}
        for s in names}
    for s in names:
        settings[s]["metrics"]["diverged_fraction"] = settings[s]["metrics"].pop("diverged")
    diffs: dict[str, dict[str, Any]] = {}
    for s in names:
        if s == reference:
            continue
        diffs[f"{s}_minus_{reference}"] = {("diverged_fraction" if m == "diverged" else m):
                                           st.paired_metric_difference(m, per_seed[s][m], per_seed[reference][m])
                                           for m in metric_names}
    # representative seed: the median accumulated error of the reference setting
    acc = np.array(per_seed[reference]["path_error_accum_m"])
    rep = int(np.argsort(acc)[len(acc) // 2])
    steps = trials[reference][0]["series_steps"]
    timeseries: dict[str, Any] = {"step": steps.tolist(), "nees_chi2_band95": st.chi2_band_95(3, n_seeds),
                                  "settings": {}}
    for s in names:
        err = np.array([t["position_error_m"] for t in trials[s]])
        nees = np.array([t["nees"] for t in trials[s]])
        timeseries["settings"][s] = {"position_error_m_mean": err.mean(0).tolist(),
                                     "nees_mean": nees.mean(0).tolist(),
                                     "nees_median": np.median(nees, 0).tolist()}
    trajectories: dict[str, Any] = {"seed": trials[reference][rep]["seed"],
                                    "landmarks_true_m": landmarks_true.tolist(),
                                    "true_path_m": trials[reference][rep]["true_path_m"].tolist(), "settings": {}}
    for s in names:
        t = trials[s][rep]
        trajectories["settings"][s] = {"est_path_m": t["est_path_m"].tolist(),
                                       "landmarks_est_m": t["landmarks_est_m"].tolist()}
    summary: dict[str, Any] = _jsonable({"settings": settings, "paired_differences": diffs,
                                         "timeseries": timeseries, "trajectories": trajectories})
    return summary


def _jsonable(obj: object) -> Any:
    """Plain JSON types; NaN/inf -> None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj
