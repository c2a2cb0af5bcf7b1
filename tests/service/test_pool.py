"""pool.WorkerPool: tasks in supervised processes, one at a time each; results and failures as plain
values; a dead or silent worker replaced, failing only its task; cancel; priorities; a bounded queue.

Oracle: what each helper task (pool_tasks.py) is known to do, and the workers' own pids (a
replaced worker's process is gone). No assertion is timed: every wait is a deadline."""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import CancelledError
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import pool_tasks  # noqa: E402

from camsensor.service.jobs.pool import (PoolClosed, PoolFull, TaskCancelled, TaskFailed, TimeLimitExceeded,  # noqa: E402
                                         WorkerLost, WorkerPool)

DEADLINE_S = 120   # a deadline on a shared 2-core machine, not a timing assertion


def wait_until(predicate, what: str):
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"{what}: not reached after {DEADLINE_S} s")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


@pytest.fixture(scope="module")
def pool():
    p = WorkerPool(2, "test pool", initializer=None)   # no OpenCV in these workers: they start faster
    yield p
    p.shutdown()


def test_results_and_failures_come_back_as_plain_values(pool):
    assert pool.submit(pool_tasks.echo, {"a": [1, 2.5]}).result(DEADLINE_S) == {"a": [1, 2.5]}
    with pytest.raises(TaskFailed) as invalid:
        pool.submit(pool_tasks.invalid, "too few images").result(DEADLINE_S)
    assert (invalid.value.kind, invalid.value.message) == ("invalid", "too few images")
    with pytest.raises(TaskFailed) as crash:
        pool.submit(pool_tasks.crash).result(DEADLINE_S)
    assert crash.value.kind == "crash" and crash.value.message == "KeyError: 'missing'"


def test_a_dead_worker_fails_only_its_task_and_is_replaced(pool):
    replaced = pool.replaced
    other = pool.submit(pool_tasks.silent, 0.5)
    with pytest.raises(WorkerLost, match="exit code 3"):
        pool.submit(pool_tasks.die).result(DEADLINE_S)
    assert other.result(DEADLINE_S) == "woke"      # the other worker's task was not touched
    assert pool.replaced == replaced + 1
    assert {pool.submit(pool_tasks.echo, k).result(DEADLINE_S) for k in range(4)} == {0, 1, 2, 3}


def test_the_watchdog_replaces_a_worker_that_sends_nothing_for_its_limit(pool):
    got = []
    future = pool.submit(pool_tasks.items_then_hang, 3, 3600, quiet_limit_s=1.0, on_event=got.append)
    wait_until(lambda: len(got) == 3, "the three items before the hang")
    worker_pid = next(w.process.pid for w in pool._workers if w.task is not None and w.task.future is future)
    with pytest.raises(TimeLimitExceeded, match="sent nothing for 1 s"):
        future.result(DEADLINE_S)
    assert got == [("item", 0, "item 0"), ("item", 1, "item 1"), ("item", 2, "item 2")]   # kept, as sent
    wait_until(lambda: not alive(worker_pid), "the silent worker's process is gone")
    assert pool.submit(pool_tasks.echo, "next").result(DEADLINE_S) == "next"   # its replacement works


def test_a_task_that_reports_keeps_its_worker_past_the_limit(pool, tmp_path):
    """Control for the watchdog: the limit is on silence, not on the task's length."""
    gate = str(tmp_path / "gate")
    future = pool.submit(pool_tasks.gated, gate, quiet_limit_s=1.0)
    wait_until(lambda: Path(gate + ".started").exists(), "the task started")
    time.sleep(2.5)   # well past the limit: the task reports progress all along
    Path(gate).write_text("")
    assert future.result(DEADLINE_S) == "through"


def test_cancel_stops_a_running_task_at_its_progress_point_and_keeps_the_worker(pool, tmp_path):
    gate = str(tmp_path / "gate")
    progress = []
    future = pool.submit(pool_tasks.gated, gate, on_event=progress.append)
    wait_until(lambda: Path(gate + ".started").exists(), "the task started")
    worker_pid = int(Path(gate + ".started").read_text())
    pool.cancel(future)
    with pytest.raises(TaskCancelled):
        future.result(DEADLINE_S)
    assert progress and progress[0][:2] == ("progress", "at the gate")
    assert alive(worker_pid)   # cancelled, not killed
    assert pool.submit(pool_tasks.echo, 1).result(DEADLINE_S) == 1


def test_priorities_order_the_queue_and_a_queued_task_can_be_dropped(tmp_path):
    one = WorkerPool(1, "one", initializer=None, max_queued=3)
    try:
        gate, log = str(tmp_path / "gate"), str(tmp_path / "log")
        blocker = one.submit(pool_tasks.gated, gate)
        wait_until(lambda: Path(gate + ".started").exists(), "the blocker runs")
        late = one.submit(pool_tasks.order, "five", log, priority=5)
        first = one.submit(pool_tasks.order, "one", log, priority=1)
        dropped = one.submit(pool_tasks.order, "three", log, priority=3)
        with pytest.raises(PoolFull):
            one.submit(pool_tasks.echo, "no room")
        one.cancel(dropped)
        with pytest.raises(CancelledError):
            dropped.result(0)
        Path(gate).write_text("")
        assert blocker.result(DEADLINE_S) == "through" and late.result(DEADLINE_S) == "five"
        assert first.result(DEADLINE_S) == "one"
        assert Path(log).read_text().split() == ["one", "five"]
    finally:
        one.shutdown()


def test_shutdown_fails_what_is_queued_and_running(tmp_path):
    one = WorkerPool(1, "one", initializer=None)
    gate = str(tmp_path / "gate")
    running = one.submit(pool_tasks.gated, gate)
    wait_until(lambda: Path(gate + ".started").exists(), "the task runs")
    worker_pid = int(Path(gate + ".started").read_text())
    queued = one.submit(pool_tasks.echo, 1)
    one.shutdown()
    for future in (running, queued):
        with pytest.raises(PoolClosed):
            future.result(DEADLINE_S)
    with pytest.raises(PoolClosed):
        one.submit(pool_tasks.echo, 2)
    wait_until(lambda: not alive(worker_pid), "the worker process is gone")
