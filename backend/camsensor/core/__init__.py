"""The pure numeric core: numpy/scipy (+ OpenCV in detection). No web, no database, no file system."""

__all__: list[str] = []
