"""Benchmark: the paper's 8225-step run, FastSLAM 2.0 with 100 particles, EKF-SLAM beside it.

    python bench/bench_slam.py [--steps 8225] [--particles 100] [--seed 0]

Prints seconds and control steps per second for each filter (world simulation timed apart).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from camsensor.core.slam.ekf_slam import run_ekf_slam
from camsensor.core.slam.fastslam2 import run_fastslam2
from camsensor.core.slam.filter_config import FilterConfig
from camsensor.core.slam.metrics import pose_errors
from camsensor.core.slam.world import WorldConfig, simulate_world
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8225)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, "
          f"cpu={cpu_model()}")
    world = WorldConfig(n_steps=args.steps)
    world_ss, filter_ss = np.random.SeedSequence(args.seed).spawn(2)
    t0 = time.perf_counter()
    run = simulate_world(world, np.random.default_rng(world_ss))
    t_world = time.perf_counter() - t0
    print(f"world: {run.n_steps} steps, {len(run.obs_step)} observations, {t_world:.2f} s")
    cfg = FilterConfig(n_particles=args.particles)
    for name, fn in (("fastslam2", lambda: run_fastslam2(run, world, cfg, np.random.default_rng(filter_ss))),
                     ("ekf-slam", lambda: run_ekf_slam(run, world, cfg))):
        t0 = time.perf_counter()
        est = fn()
        dt = time.perf_counter() - t0
        accum = pose_errors(run.true_pose, est.pose_mean)[0].sum()
        extra = f", {args.particles} particles" if name == "fastslam2" else ""
        print(f"{name:10s}: {dt:6.2f} s  {run.n_steps / dt:8.0f} steps/s{extra}  "
              f"(accumulated path error {accum:.4g} m)")


if __name__ == "__main__":
    main()
