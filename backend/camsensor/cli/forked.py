"""Run a call in a forked copy of this process, for the CLI's second core.

`ForkExecutor().submit(fn)` forks: the child already holds every input fn needs (no pickling
of arguments), runs fn and sends its pickled result back through a pipe; `result()` waits for
it. run_analysis submits its cross-validation so that it runs beside the statistics. Where a
fork is not safe (not Linux, other Python threads running, one CPU) `available()` says no and
the caller runs in line. A child that dies without an answer (killed, out of memory) is not an
error of the call: `result()` then runs fn here.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable

from ..settings import default_workers


def available() -> bool:
    return sys.platform.startswith("linux") and threading.active_count() == 1 and default_workers() > 1


class ForkedCall:
    def __init__(self, fn: Callable):
        self._fn = fn
        read_fd, write_fd = os.pipe()
        self._pid = os.fork()
        if self._pid == 0:   # the child: answer and leave without running the parent's exit handlers
            os.close(read_fd)
            try:
                payload = pickle.dumps((True, fn()))
            except BaseException as exc:   # noqa: BLE001 -- the parent re-raises it
                try:
                    payload = pickle.dumps((False, exc))
                except Exception:   # noqa: BLE001 -- an exception that does not pickle
                    payload = pickle.dumps((False, RuntimeError(repr(exc))))
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(payload)
            os._exit(0)
        os.close(write_fd)
        self._read_fd = read_fd
        self._reaped = False

    def cancel(self) -> bool:
        """Stop the child (the caller failed and will not read its answer) and reap it;
        False when its answer was already read."""
        if self._reaped:
            return False
        os.kill(self._pid, signal.SIGKILL)   # not yet reaped: the pid is still our child's
        os.waitpid(self._pid, 0)
        os.close(self._read_fd)
        self._reaped = True
        return True

    def result(self):
        with os.fdopen(self._read_fd, "rb") as pipe:
            payload = pipe.read()
        os.waitpid(self._pid, 0)
        self._reaped = True
        if not payload:   # the child died before answering
            return self._fn()
        ok, value = pickle.loads(payload)
        if not ok:
            raise value
        return value


class ForkExecutor:
    """submit(fn) -> ForkedCall (the subset of concurrent.futures.Executor run_analysis uses)."""

    def submit(self, fn: Callable) -> ForkedCall:
        return ForkedCall(fn)
