"""The executor interface the JobRunner uses (implementations: local.py, dask_cluster.py).

An executor runs tasks (`fn(channel, *args) -> bytes`, see channel.py and outcome.py) somewhere
else and hands back what they return and report; it never writes the store. The runner, in the
web process, checks and stores everything (it is the store's single writer).
"""

from __future__ import annotations

from concurrent.futures import Future

class ClusterUnavailable(Exception):
    """The cluster cannot be reached, or has no workers: the message says what to do."""


DETECT_HELP = ("re-encode it (e.g. as PNG or a baseline JPEG) or reduce it; the limit is "
               "CAMSENSOR_DETECT_TIME_LIMIT_S")


class RunningJob:
    """A job's task (an analysis or a simulation) on an executor, as the runner follows it."""

    def wait(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for the task to end; whether it has."""
        raise NotImplementedError

    def result(self) -> bytes:
        """What the task returned (raises what it raised, or why it was lost)."""
        raise NotImplementedError

    def progress(self) -> tuple[str, float] | None:
        """The latest (stage, fraction) the task reported, checked (channel.progress_event)."""
        raise NotImplementedError

    def cancel(self) -> None:
        """Ask the task to stop (it does at its next progress point)."""
        raise NotImplementedError

    def check(self) -> None:
        """Raise when the task can never finish (e.g. a cluster without workers for too long)."""


class Executor:
    """What the JobRunner asks of the place work runs. Every method may be called from any thread,
    and none waits on the cluster without a time limit."""

    kind = "?"
    max_jobs = 1   # jobs that may run at once (the runner's coordinator threads)
    interactive_waits = True   # interactive() may wait (for a cluster): call it off the event loop

    def parallelism(self) -> int:
        """How many tasks can run at once (sizes the detection chunks); never blocks."""
        raise NotImplementedError

    def detect(self, store, board_dict: dict, images: list[tuple[int, str, str]]) -> Future:
        """Detect these images, (image_id, file_name, name) each; the future resolves to their checked
        detections (outcome.check_detection) in order. Nothing is stored here."""
        raise NotImplementedError

    def start(self, fn, *args, name: str = "job") -> RunningJob:
        """Start a job's task fn(channel, *args); `name` labels it (e.g. "analysis-7")."""
        raise NotImplementedError

    def provenance(self) -> dict:
        """Where jobs run, for a result's provenance (the task adds its worker)."""
        return {"kind": self.kind}

    def interactive(self, fn, *args, priority: int = 0) -> Future:
        """Start a short task a user waits for (a preview, a comparison) on the executor's small pool
        for them, under its time limit; PoolFull when too many wait already."""
        raise NotImplementedError

    def image_for_worker(self, store, file_name: str) -> str | bytes:
        """A stored image as a worker reads it: its path where the workers see the data dir, else its bytes."""
        raise NotImplementedError

    def call(self, fn, *args) -> bytes:
        """fn(channel, *args) where OpenCV may be loaded (not this process); waits for its result."""
        raise NotImplementedError

    def check(self) -> None:
        """Raise (ClusterUnavailable) when work sent now can never finish; never blocks."""

    def killed_by_its_task(self, exc: BaseException) -> bool:
        """Whether `exc` says the task's own work ended its worker (out of memory, the watchdog)."""
        return False

    def lost_work(self, exc: BaseException, what: str) -> str | None:
        """The reason to show when `exc` means the work was lost (a worker, the pool, the cluster),
        None when it is a bug in the task."""
        raise NotImplementedError

    def describe(self) -> dict:
        """{kind, workers, scheduler, message} for /api/health and the dashboard; never blocks."""
        raise NotImplementedError

    def warm_up(self) -> None:
        """Start the workers (or the connection) now rather than at the first job."""

    def shutdown(self) -> None:
        """Stop now: running work is abandoned (its jobs end `interrupted`)."""
