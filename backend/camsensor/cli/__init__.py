"""The `camsensor` command line: analyze, demo, serve, simulate."""

import os

# Before numpy loads: its OpenBLAS starts one thread per core for larger products, and beside
# the forked cross-validation (cli/forked.py), the detection workers or a busy machine those
# threads spin for the cores the work needs (a 405-image analysis took 2.8 s instead of 1.2 s).
# The pipeline's products are small and batched: one thread each. A user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .main import main  # noqa: E402

__all__ = ["main"]
