"""The pure numeric core: numpy/scipy (+ OpenCV in detection). No web, no database, no file system."""
