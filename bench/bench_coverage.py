"""Coverage of the image-bootstrap 95% intervals and the form choice, on known truth.

Oracle: core/synthetic_residuals.py. Four sessions at 0.6 / 0.9 / 1.2 / 1.5 m (+-5 cm), each
of `images` images of 48 corners; each image's sigma is sigma(r_i) times a lognormal factor of
~`spread` (E[sigma_i^2] = sigma(r_i)^2). Truths: constant 0.3 px and linear 0.15 + 0.2 r px. Per
seed: the fit with the true form forced, and with form="auto". Printed per configuration (images
per session x spread): how often the 95% intervals hold the truth (group sigma: sqrt(E sigma(r)^2)
over the band; parameters: the generator's), with the seed count and the binomial sd of a rate
at 0.95, and how often QAIC and plain AIC choose each form; then the runtime.

The seeds run in a process pool (--workers, default: every core), each worker with one BLAS
thread; the results do not depend on the worker count.

    python bench/bench_coverage.py [--seeds 400] [--images 5,10,25] [--spread 0,0.4] [--workers N]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # one thread per worker: the pool uses the cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402

import numpy as np  # noqa: E402

from camsensor.core.range_model import fit_range_model  # noqa: E402
from camsensor.core.synthetic_residuals import overdispersed_residuals  # noqa: E402

CENTRES = (0.6, 0.9, 1.2, 1.5)
TRUTHS = {"constant": ({"c0_px": 0.3}, "sigma = 0.3 px"),
          "linear": ({"a_px_per_m": 0.2, "b_px": 0.15}, "sigma = 0.15 + 0.2 r px")}


def _sigma(truth: str):
    if truth == "constant":
        return lambda r: 0.3 + 0.0 * r
    return lambda r: 0.15 + 0.2 * r


def one_seed(job: tuple) -> dict:
    """Hits of one seed: (truth, images, spread, resamples, seed) -> counts."""
    truth, images, spread, resamples, seed = job
    params, _ = TRUTHS[truth]
    smp = overdispersed_residuals(_sigma(truth), CENTRES, np.random.default_rng(seed), images_per_group=images,
                                  spread=spread)
    groups, sums = smp.group_sigmas(), smp.image_sums()
    m = fit_range_model(groups, form=truth, images=sums, n_resamples=resamples,
                        rng=np.random.default_rng(10_000 + seed), per_axis=False)
    out = {"group_hits": 0, "groups": 0, "params": {}, "analytic": {}}
    for g, s in zip(m.groups, smp.true_group_sigma_px):
        ci = g.get("sigma_ci95_px")
        out["group_hits"] += bool(ci and ci[0] <= s <= ci[1])
        out["groups"] += 1
    alt = next(a for a in m.alternatives if a["form"] == truth)
    for name, value in params.items():
        out["params"][name] = alt["ci95"][name][0] <= value <= alt["ci95"][name][1]
        out["analytic"][name] = alt["ci95_analytic"][name][0] <= value <= alt["ci95_analytic"][name][1]
    auto = fit_range_model(groups, form="auto", images=sums, n_resamples=resamples,
                           rng=np.random.default_rng(10_000 + seed), per_axis=False)
    out.update(qaic=auto.form, aic=auto.fit["aic_preferred_form"], c_hat=auto.fit["c_hat"])
    return out


def run(pool, truth: str, images: int, spread: float, seeds: int, resamples: int) -> dict:
    results = pool.map(one_seed, [(truth, images, spread, resamples, s) for s in range(seeds)], chunksize=8)
    params, _ = TRUTHS[truth]
    return {
        "group": sum(r["group_hits"] for r in results) / sum(r["groups"] for r in results),
        "n_groups": sum(r["groups"] for r in results),
        "params": {n: float(np.mean([r["params"][n] for r in results])) for n in params},
        "analytic": {n: float(np.mean([r["analytic"][n] for r in results])) for n in params},
        "qaic": Counter(r["qaic"] for r in results), "aic": Counter(r["aic"] for r in results),
        "c_hat": float(np.median([r["c_hat"] for r in results])),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=400)
    parser.add_argument("--images", default="5,10,25", help="images per session, comma-separated")
    parser.add_argument("--spread", default="0,0.4", help="lognormal sd of the per-image sigma, comma-separated")
    parser.add_argument("--resamples", type=int, default=999)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    images = [int(v) for v in args.images.split(",")]
    spreads = [float(v) for v in args.spread.split(",")]
    sd = np.sqrt(0.95 * 0.05 / args.seeds)
    print(f"{args.seeds} seeds per configuration, 4 sessions x 48 corners per image, {args.resamples} resamples, "
          f"{args.workers} worker processes; nominal 0.95, accepted 0.93-0.97 (binomial sd of a rate "
          f"{sd:.3f} per parameter, {sd / 2:.3f} over the 4 groups)")
    print(f"\n{'images':>6} {'spread':>6}  {'truth':<9} {'group sigma':>11}  parameters (bootstrap; Birge normal)"
          f"{'':>6}form by QAIC")
    started = time.perf_counter()
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(args.workers) as pool:
        for n in images:
            for spread in spreads:
                for truth in TRUTHS:
                    t0 = time.perf_counter()
                    r = run(pool, truth, n, spread, args.seeds, args.resamples)
                    pars = "  ".join(f"{k} {v:.3f} ({r['analytic'][k]:.3f})" for k, v in r["params"].items())
                    share = ", ".join(f"{k} {v / args.seeds:.2f}" for k, v in r["qaic"].most_common())
                    print(f"{n:>6} {spread:>6.2f}  {truth:<9} {r['group']:>11.3f}  {pars:<44}{share}   "
                          f"(c-hat {r['c_hat']:.1f}, {time.perf_counter() - t0:.1f} s)", flush=True)
    print(f"\nruntime {time.perf_counter() - started:.1f} s on {args.workers} workers")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
