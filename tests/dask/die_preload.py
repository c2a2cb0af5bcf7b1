"""A `dask worker --preload` module for the watchdog tests: detecting an image whose name starts with
"die-" ends the worker process, as a decode that runs out of memory would. Not part of camsensor:
only these tests load it."""

from __future__ import annotations

import os

from camsensor.service.jobs import analysis_task

# setdefault: a worker may run the preload more than once; wrap the original only
_detect_image = analysis_task.__dict__.setdefault("_honest_detect_image", analysis_task.detect_image)


def _dying_detect_image(image, board, name, method="auto"):
    if name.startswith("die-"):
        os._exit(9)
    return _detect_image(image, board, name, method)


analysis_task.detect_image = _dying_detect_image
