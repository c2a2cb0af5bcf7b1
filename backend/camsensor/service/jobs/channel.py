"""What a task running in a worker may send home, the same on the local pool and on Dask.

A task gets a Channel as its first argument: `channel.progress(stage, fraction)` reports
progress (throttled) and is where a cancel is noticed (it raises Cancelled);
`channel.item(index, value)` hands over one finished piece (a detected image) at once, so a
task stopped later loses none. Where events travel is the channel's business: the pool
worker's pipe (pool.PipeChannel), the Dask scheduler (executors/dask_tasks.DaskChannel), or
nowhere (Channel itself, for work run in this process). The task never touches SQLite: the
web process stores what comes back.
"""

from __future__ import annotations

import math
import time

PROGRESS_INTERVAL_S = 0.2   # send progress at most this often (plus at every stage change)
MAX_STAGE_CHARS = 120       # a stage is a short phrase ("detecting corners (3/40)")


class Cancelled(Exception):
    """The job was cancelled: the task stops at its next progress point."""


class Channel:
    """The base channel sends nothing and is never cancelled; subclasses define send() and cancelled().

    `start` and `span` map the task's own 0..1 onto the job's progress bar (an analysis whose
    detection phase took the first half reports from 0.5 to 1)."""

    def __init__(self, start: float = 0.0, span: float = 1.0):
        self.start, self.span = start, span
        self.where: dict = {}   # where the task runs, for a result's provenance (a Dask worker's address)
        self._last_stage: str | None = None
        self._last_time = 0.0

    def send(self, event: tuple) -> None:
        """Pass an event home: ("progress", stage, fraction) or ("item", index, value)."""

    def cancelled(self) -> bool:
        return False

    def scaled(self, start: float, span: float) -> Channel:
        """This channel, from now on reporting `fraction` as start + span * fraction."""
        self.start, self.span = start, span
        return self

    def progress(self, stage: str, fraction: float) -> None:
        now = time.monotonic()
        if stage == self._last_stage and now - self._last_time < PROGRESS_INTERVAL_S:
            return
        self._last_stage, self._last_time = stage, now
        if self.cancelled():
            raise Cancelled
        self.send(("progress", str(stage)[:MAX_STAGE_CHARS], self.start + self.span * float(fraction)))

    def item(self, index: int, value) -> None:
        self.send(("item", int(index), value))


def progress_event(event) -> tuple[str, float] | None:
    """(stage, fraction) of a ("progress", stage, fraction) event from a worker, checked: a short
    string and a finite number clamped to [0, 1]; None for anything else (it is ignored)."""
    if not (isinstance(event, (tuple, list)) and len(event) == 3 and event[0] == "progress"):
        return None
    _, stage, fraction = event
    if not isinstance(stage, str) or isinstance(fraction, bool) or not isinstance(fraction, (int, float)):
        return None
    if not math.isfinite(fraction):
        return None
    return stage[:MAX_STAGE_CHARS], min(max(float(fraction), 0.0), 1.0)


def json_safe(value):
    """NaN/inf -> None, so the stored result is strict JSON a browser can parse."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def preload_task(_channel: Channel) -> None:
    """Import the heavy modules once per worker, so the first analysis does not wait for it."""
    from ...core import analysis, detection  # noqa: F401
