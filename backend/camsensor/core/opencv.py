"""`cv2`, imported on first use.

Reading a corners file and the Detection type need no OpenCV, and its import costs 0.06-0.1 s of
every `analyze --corners`; the detection modules take `cv2` from here.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

__all__ = ["cv2"]


class _LazyOpenCV:
    """Stands for the cv2 module and imports it when an attribute is first read."""

    _module: ModuleType | None = None

    def __getattr__(self, name: str) -> Any:
        module = _LazyOpenCV._module
        if module is None:
            import cv2 as module
            _LazyOpenCV._module = module
        return getattr(module, name)


cv2 = _LazyOpenCV()
