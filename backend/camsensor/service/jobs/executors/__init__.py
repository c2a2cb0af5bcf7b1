"""Where the job runner's work runs: one small interface, two implementations.

- `local` (LocalExecutor, the default): supervised worker processes on this machine (pool.py).
- `dask` (DaskExecutor): a `distributed.Client` connected to a Dask scheduler
  (CAMSENSOR_DASK_SCHEDULER, `camsensor serve --dask-scheduler ADDR`).

Both run the same tasks (analysis_task.py, simulation_task.py, preview_task.py, ...), which
return plain data and report progress as events; neither touches SQLite. The runner
(runner.py), in the web process, checks what comes back and stores it: the store's single
writer. It also keeps what is the same for both: the job states, which images need detection,
the coordinator threads, progress of the detection phase, cancels and the failure reasons.
"""

from __future__ import annotations

from .base import Executor, RunningJob


def make_executor(settings, workers: int | None = None) -> Executor:
    """The executor the settings ask for: dask when a scheduler is set, else the local pool."""
    if getattr(settings, "dask_scheduler", None):
        from .dask_cluster import DaskExecutor

        return DaskExecutor(settings)
    from .local import LocalExecutor

    return LocalExecutor(workers or settings.workers, settings.preview_workers, settings.detect_time_limit_s,
                         settings.preview_time_limit_s, settings.preview_queue)


__all__ = ["Executor", "RunningJob", "make_executor"]
