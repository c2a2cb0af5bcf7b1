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


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate", help="run the SLAM sensitivity study (paper sec. 2.2, or a camera's R(range))",
        description="Run a SLAM experiment over paired seeds and write the result JSON.")
    p.add_argument("--experiment", required=True, choices=("paper-table2", "visual"))
    p.add_argument("--seeds", type=int, default=20, help="number of paired seeds (default 20)")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (seeds are consecutive)")
    p.add_argument("--model", help="visual: sensor-model JSON file, or builtin:paper-bands | builtin:increasing")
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
    if args.model is not None:
        if args.experiment != "visual":
            raise ValueError("--model applies to --experiment visual only")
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
    if args.experiment == "visual" and ("landmark_stride" in cfg or "n_particles" in cfg or "association" in cfg):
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
    header = ["setting"] + list(SUMMARY_METRICS)
    table = [header] + [[name] + [_fmt(s["metrics"][m]) for m in SUMMARY_METRICS]
                        for name, s in result["settings"].items()]
    for name, d in result["paired_differences"].items():
        table.append([name] + [_fmt(d[m]) if m in d else "" for m in SUMMARY_METRICS])
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    rows += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in table]
    return "\n".join(rows)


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
