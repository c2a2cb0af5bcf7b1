"""The CLI runs the cross-validation in a forked copy of itself (cli/forked.py) beside the
statistics. Oracles: identity with the in-line run (the same seeded computation), and the
fallbacks' own contracts (an exception comes back as itself; a child that dies without an
answer makes result() run the call here)."""

import json
import os
import sys

import pytest

from camsensor.cli import forked
from camsensor.core.analysis import AnalysisOptions, run_analysis
from camsensor.core.synthetic import DEMO_BOARD

from known_truth import synthetic_inputs   # bench/known_truth.py

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is used on Linux only")


def test_an_analysis_with_the_forked_validation_equals_the_inline_one():
    _, sessions, images = synthetic_inputs(seed=2, n_per_band=8)
    options = AnalysisOptions(model="paper", range_bins=3)
    inline = run_analysis(DEMO_BOARD, sessions, images, options)
    calls = []

    class CountingExecutor(forked.ForkExecutor):
        def submit(self, fn):
            calls.append(fn)
            return super().submit(fn)

    forked_run = run_analysis(DEMO_BOARD, sessions, images, options, executor=CountingExecutor())
    assert len(calls) == 1        # the validation, and the tagged groups' Henze-Zirkler tests, went to the executor
    assert forked_run["validation"]["k"] == 5 and "coverage95" in forked_run["validation"]
    tagged = [g for g in forked_run["groups"] if g["source"] == "tag"]
    assert tagged and all("p" in g["tests"]["bivariate"]["henze_zirkler"] for g in tagged)
    for run in (inline, forked_run):    # the one key that differs by design: when the file was made
        run["sensor_model"]["provenance"].pop("created_utc")
    assert json.dumps(forked_run, sort_keys=True) == json.dumps(inline, sort_keys=True)


def test_no_folds_submit_nothing():
    _, sessions, images = synthetic_inputs(seed=2, n_per_band=3)

    class Refusing:
        def submit(self, fn):
            raise AssertionError("nothing to run beside the statistics")

    out = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", validation_folds=0),
                       executor=Refusing())
    assert out["validation"]["skipped"] == "validation_folds = 0"


def test_a_forked_call_returns_its_value_and_raises_its_exception():
    parent = os.getpid()
    assert forked.ForkedCall(lambda: (os.getpid() != parent, [1.5, "x"])).result() == (True, [1.5, "x"])

    def fails():
        raise ValueError("the board poses do not determine the focal length")

    with pytest.raises(ValueError, match="do not determine the focal length"):
        forked.ForkedCall(fails).result()


def test_a_child_that_dies_without_answering_is_run_here():
    parent = os.getpid()

    def dies_in_the_child():
        if os.getpid() != parent:
            os._exit(3)           # as if killed: no answer on the pipe
        return "computed in the parent"

    assert forked.ForkedCall(dies_in_the_child).result() == "computed in the parent"


def test_available_only_without_other_threads(monkeypatch):
    import threading

    monkeypatch.setattr(forked, "default_workers", lambda: 2)
    assert forked.available() is (threading.active_count() == 1)
    monkeypatch.setattr(threading, "active_count", lambda: 2)
    assert forked.available() is False
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    monkeypatch.setattr(forked, "default_workers", lambda: 1)
    assert forked.available() is False


def test_a_failing_analysis_stops_its_forked_validation(monkeypatch):
    # The statistics fail after the validation was forked: the child is killed and reaped (no
    # orphan left computing), and the error reaches the caller unchanged.
    import camsensor.core.analysis as analysis

    _, sessions, images = synthetic_inputs(seed=2, n_per_band=3)
    calls = []

    class Recording(forked.ForkExecutor):
        def submit(self, fn):
            calls.append(super().submit(lambda: (fn(), __import__("time").sleep(30))[0]))
            return calls[-1]

    def broken(*args, **kwargs):
        raise ValueError("the range model cannot be fitted")

    monkeypatch.setattr(analysis, "fit_range_model", broken)
    with pytest.raises(ValueError, match="cannot be fitted"):
        run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"), executor=Recording())
    (call,) = calls
    assert call._reaped
    with pytest.raises(ChildProcessError):
        os.waitpid(call._pid, os.WNOHANG)                      # reaped: no child of that pid is left
    assert call.cancel() is False                              # and a second cancel is a no-op
