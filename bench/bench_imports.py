"""Import cost: this checkout's package against another revision's, whole process against whole process.

    python bench/bench_imports.py --against REV [--rounds 7]

REV's backend/ is extracted with `git archive` into a temporary folder; both trees are
byte-compiled once (as an installed package is). Each workload is a fresh Python process run
with PYTHONPATH set to one tree, timed from start to exit; every round runs every workload on
both trees in turn (interleaved, so a burst of load on the shared machine hits both alike), and
the median per side is printed with the ratio to REV's.

Workloads:
- `import camsensor.core.analysis`: what every CLI run and worker imports;
- the same plus one `normality.normality_tests` call (Shapiro-Wilk's first use);
- `python -m camsensor.cli analyze --corners F --quiet`: a 39-image synthetic corners file
  (bench_cli.write_corners: 9x6 board, 640x480 opencv5 camera, 0.2 px noise, 3 tagged sessions).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_cli import SQUARE_MM, camera_for, write_corners   # bench/ is the script folder
from camsensor.core.board import BoardSpec

ROOT = Path(__file__).resolve().parents[1]


def workloads(corners: Path, out: Path) -> dict[str, list[str]]:
    return {
        "import camsensor.core.analysis": ["-c", "import camsensor.core.analysis"],
        "import + normality_tests": ["-c", "import numpy as np; from camsensor.core import analysis, normality; "
                                           "normality.normality_tests(np.random.default_rng(1).normal(size=300))"],
        "analyze --corners (39 images)": ["-m", "camsensor.cli", "analyze", "--corners", str(corners),
                                          "--out", str(out), "--quiet"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", required=True, help="the git revision to compare with (e.g. main)")
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="camsensor-imports-") as tmp:
        tmp = Path(tmp)
        other = tmp / "other"
        other.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.against, "backend"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(other)], input=archive, check=True)
        sides = {args.against: other / "backend", "this checkout": ROOT / "backend"}
        for path in sides.values():
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(path / "camsensor")], check=True)
        corners = write_corners(39, BoardSpec.chessboard(9, 6, SQUARE_MM), camera_for("vga"), 0.2,
                                np.random.default_rng(0), tmp)
        work = workloads(corners, tmp / "model.json")
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        print(f"load average {os.getloadavg()[0]:.1f}; {args.rounds} interleaved rounds; median wall time of "
              f"a fresh process")
        times: dict[tuple[str, str], list[float]] = {(w, s): [] for w in work for s in sides}
        for _ in range(args.rounds):
            for w, argv in work.items():
                for s, path in sides.items():
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, *argv], env={**env, "PYTHONPATH": str(path)}, check=True,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    times[(w, s)].append(time.perf_counter() - t0)
        print(f"{'workload':<32}" + "".join(f"{s[:20]:>22}" for s in sides) + f"{'ratio':>8}")
        for w in work:
            med = [statistics.median(times[(w, s)]) for s in sides]
            print(f"{w:<32}" + "".join(f"{m:>20.3f} s" for m in med) + f"{med[1] / med[0]:>7.2f}x")
        print(f"ratio: this checkout's / {args.against}'s (above 1: this checkout is slower); "
              f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
