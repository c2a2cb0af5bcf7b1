"""The `camsensor` command line: analyze, demo, serve, simulate."""

import os
import sys

# Before numpy loads: its OpenBLAS starts one thread per core for larger products, and beside
# the forked cross-validation (cli/forked.py), the detection workers or a busy machine those
# threads spin for the cores the work needs (a 405-image analysis took 2.8 s instead of 1.2 s).
# The pipeline's products are small and batched: one thread each. A user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .main import main  # noqa: E402

__all__ = ["main", "run"]


def observed() -> bool:
    """Is a profiler, tracer or debugger watching this process (cProfile, profile, pdb, coverage)?
    They report when the interpreter exits normally, so `run` must not cut that short."""
    if sys.getprofile() is not None or sys.gettrace() is not None:
        return True
    monitoring = getattr(sys, "monitoring", None)   # Python >= 3.12: cProfile and others may use it
    return monitoring is not None and any(monitoring.get_tool(tool) is not None for tool in range(6))


def run() -> None:
    """The `camsensor` command. After a successful `analyze` it exits at once: every file is
    written and closed and every worker joined by then; what is left is the interpreter freeing
    each object of the result and each module one by one, which serves no one. Everything else
    exits the ordinary way, `serve` above all: its worker pool's semaphores are released by
    multiprocessing's exit handler, which an immediate exit skips (the resource tracker then
    reports them as leaked). So does any command under a profiler or tracer, which prints its
    report at exit."""
    code = main()
    if sys.argv[1:2] != ["analyze"] or code != 0 or observed():
        raise SystemExit(code)
    if "logging" in sys.modules:   # its handlers flushed and closed, as at a normal exit
        sys.modules["logging"].shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed pipe (camsensor ... | head): nothing more to say
            pass
    os._exit(code)
