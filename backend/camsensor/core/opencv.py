"""`cv2`, imported on first use: reading a corners file, the Detection type and the image header
parser need no OpenCV, and its import costs 0.06-0.1 s of every `analyze --corners` (the web
process, which imports these modules' types, never loads it)."""

from __future__ import annotations


class _LazyOpenCV:
    _module = None

    def __getattr__(self, name):
        module = _LazyOpenCV._module
        if module is None:
            import cv2 as module
            _LazyOpenCV._module = module
        return getattr(module, name)


cv2 = _LazyOpenCV()
