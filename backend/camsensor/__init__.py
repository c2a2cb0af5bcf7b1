"""camsensor: camera calibration plus a range-dependent pixel-noise model R(range)."""

from ._version import __version__


def load_model(path):
    """Load a sensor-model JSON file written by camsensor (docs/sensor-model.md)."""
    from camsensor.core.sensor_model import load_model as _load

    return _load(path)


__all__ = ["__version__", "load_model"]
