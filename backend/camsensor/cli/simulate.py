"""`camsensor simulate`: the SLAM sensitivity experiments from the command line.

camsensor's CLI (cli/main.py) adds it with `add_parser(subparsers)`, which makes `run(args)` the command;
`python -m camsensor.cli.simulate simulate ...` also works on its own. All file I/O lives here.
"""

from __future__ import annotations

import argparse
import json
import sys

from .output import check_outputs, write_text

SUMMARY_METRICS = ("path_error_accum_m", "path_error_rms_m", "landmark_error_rms_m", "nees", "diverged_fraction")
FRONT_END_METRICS = ("path_error_accum_m", "path_error_rms_m", "nees", "nees_in_95_fraction", "nis")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate", help="run the SLAM sensitivity study (paper sec. 2.2, or a camera's R(range))",
        description="Run a SLAM experiment over paired seeds and write the result JSON.")
    p.add_argument("--experiment", required=True, choices=("paper-table2", "visual", "front-ends"),
                   help="front-ends: each SLAM system's default pixel noise against the measured noise of the "
                        "feature it tracks (needs --model with a detector_noise section)")
    p.add_argument("--seeds", type=int, default=20, help="number of paired seeds (default 20)")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (seeds are consecutive)")
    p.add_argument("--model", help="visual: sensor-model JSON file, or builtin:paper-bands | builtin:increasing; "
                                   "front-ends: a sensor-model JSON file with detector noise")
    p.add_argument("--systems", help="front-ends: comma-separated, of orbslam3, vins, openvins, basalt, kimera "
                                     "(default all)")
    p.add_argument("--steps", default=None,
                   help="control steps per run (default 8225, the paper's); 'laps' runs the two laps (~17,400)")
    p.add_argument("--particles", type=int, help="FastSLAM particles (default 100)")
    p.add_argument("--association", choices=("known", "unknown"), help="data association (default known)")
    p.add_argument("--landmark-stride", type=int, help="keep every k-th landmark of the map (paper-table2)")
    p.add_argument("--estimate", choices=("mean", "best"), help="scored estimate (default mean)")
    p.add_argument("--filter", choices=("fastslam2", "ekf"), help="primary filter of paper-table2")
    p.add_argument("--no-ekf-reference", action="store_true", help="skip the EKF-SLAM reference runs")
    p.add_argument("--out", required=True, help="result JSON path")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)
    return p


def _config(args) -> dict:
    cfg: dict = {}
    if args.steps is not None:
        if str(args.steps).lower() == "laps":
            cfg["n_steps"] = None
        else:
            try:
                cfg["n_steps"] = int(args.steps)
            except ValueError:
                raise ValueError(f"--steps must be a whole number or 'laps', not {args.steps!r}") from None
            if cfg["n_steps"] < 1:
                raise ValueError("--steps must be >= 1")
    for opt, key in (("particles", "n_particles"), ("association", "association"),
                     ("landmark_stride", "landmark_stride"), ("estimate", "estimate"), ("filter", "filter")):
        value = getattr(args, opt)
        if value is not None:
            cfg[key] = value
    if args.no_ekf_reference:
        cfg["reference_ekf"] = False
    if args.experiment == "front-ends" and (args.model is None or args.model.startswith("builtin:")):
        raise ValueError("--experiment front-ends needs --model model.json, a sensor model with detector noise "
                         "(camsensor analyze --detector-noise orb,klt --out model.json)")
    if getattr(args, "systems", None):
        if args.experiment != "front-ends":
            raise ValueError("--systems applies to --experiment front-ends only")
        cfg["systems"] = [x.strip() for x in args.systems.split(",") if x.strip()]
    if args.model is not None:
        if args.experiment == "paper-table2":
            raise ValueError("--model applies to --experiment visual and front-ends only")
        if args.model.startswith("builtin:"):
            cfg["sensor_model"] = args.model.split(":", 1)[1]
        else:
            try:
                with open(args.model, encoding="utf-8") as fh:
                    cfg["sensor_model"] = json.load(fh)
            except OSError as exc:
                raise ValueError(f"cannot read --model {args.model}: {exc.strerror}") from None
            except json.JSONDecodeError as exc:
                raise ValueError(f"--model {args.model} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if args.experiment != "paper-table2" and ("landmark_stride" in cfg or "n_particles" in cfg or "association" in cfg):
        raise ValueError("--landmark-stride, --particles and --association apply to paper-table2 only")
    return cfg


def _fmt(summary: dict) -> str:
    mean, (lo, hi) = summary.get("mean"), summary.get("ci95", [None, None])
    if mean is None:
        return "n/a"
    def g(x):
        return "?" if x is None else f"{x:.4g}"
    return f"{g(mean)} [{g(lo)}, {g(hi)}]"


def summary_table(result: dict) -> str:
    rows = [f"{result['experiment']} ({result['filter']}, estimate={result['estimate_scored']}, "
            f"{len(result['seeds'])} seeds, {result['config']['n_steps_run']} steps): mean [95% CI]"]
    if result["experiment"] == "front-ends":
        for det, agg in result["detectors"].items():
            rows += ["", f"truth: the measured {det.upper()} noise; R of the filter:"]
            rows += _table(agg, FRONT_END_METRICS)
        return "\n".join(rows)
    return "\n".join(rows + _table(result, SUMMARY_METRICS))


def _table(agg: dict, metrics) -> list[str]:
    header = ["setting"] + list(metrics)
    table = [header] + [[name] + [_fmt(s["metrics"][m]) for m in metrics] for name, s in agg["settings"].items()]
    for name, d in agg["paired_differences"].items():
        table.append([name] + [_fmt(d[m]) if m in d else "" for m in metrics])
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in table]


def run(args) -> int:
    from camsensor.core.slam.experiments import run_experiment

    try:
        if args.seeds < 1:
            raise ValueError("--seeds must be >= 1")
        model = [args.model] if args.model and not args.model.startswith("builtin:") else []
        check_outputs({"--out": args.out}, {"sensor model": model})
        cfg = _config(args)
        seeds = list(range(args.seed_start, args.seed_start + args.seeds))
        progress = None if args.quiet else (lambda f, msg: print(msg, file=sys.stderr, flush=True))
        result = run_experiment(args.experiment, cfg, seeds, progress=progress)
        write_text(args.out, json.dumps(result, allow_nan=False))
    except ValueError as exc:
        print(f"camsensor: error: {exc}", file=sys.stderr)
        return 2
    print(summary_table(result))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="camsensor")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
