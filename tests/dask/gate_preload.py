"""A `dask worker --preload` module for the fault tests: it holds an analysis whose project name
starts with "gated" at a gate, so a test can act while the task is surely running (kill its
worker, cancel it, stop the server) without racing a fast pipeline.

At the gate the task writes started-<pid> in $CAMSENSOR_TEST_GATE_DIR and waits for the file
`release` there, reporting progress meanwhile (the task's cancel point); a cancel that reaches
the task writes cancelled-<pid>. Not part of camsensor: only these tests load it."""

from __future__ import annotations

import os
import time
from pathlib import Path

from camsensor.service.jobs import analysis_task

# setdefault: a worker may run the preload more than once; wrap the original only
_analysis_result = analysis_task.__dict__.setdefault("_ungated_analysis_result", analysis_task.analysis_result)


def _gated_analysis_result(inputs, cached, analysis_id, progress, executor):
    gate = os.environ.get("CAMSENSOR_TEST_GATE_DIR")
    if gate and str(inputs.get("project_name", "")).startswith("gated"):
        gate_dir = Path(gate)
        (gate_dir / f"started-{os.getpid()}").write_text(str(analysis_id))
        try:
            while not (gate_dir / "release").exists():
                progress("at the test gate", 0.0)
                time.sleep(0.05)
        except BaseException:
            (gate_dir / f"cancelled-{os.getpid()}").write_text(str(analysis_id))
            raise
    return _analysis_result(inputs, cached, analysis_id, progress, executor)


analysis_task.analysis_result = _gated_analysis_result
